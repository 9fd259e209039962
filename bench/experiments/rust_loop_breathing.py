"""Issue #16: a 10 Hz breathing policy, or an ensemble directory exported as one graph
(``us_train.train.export_ensemble``), in the Rust loop (``us-runtime``: iceoryx2 nodes, tract,
lockstep) on the first N scans of a Python evaluation of it, and the agreement of the two loops:
the same outcome scan by scan (McNemar), and the Python env replayed with the Rust loop's own
commands, torch's action against tract's at every state (``rust_loop.replay``). The demo does
this for its own policy (report/index.md, "Rust = Python").

``python rust_loop_breathing.py POLICY QUALITY EVAL.json NAME OUT [N=50]`` (after
``cargo build -p us_runtime``); writes OUT/models, OUT/rust (the session, its MCAP logs and
summary) and OUT/rust_eval.json.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from us_train import common
from us_train.train import eval as evaluate
from us_train.train import export, rust_loop

#: The runtime binary `cargo build -p us_runtime` writes.
US_RUNTIME = Path("target/debug/us-runtime")


def main(argv: list[str]) -> None:
    """Entry point."""
    policy, quality, eval_path, name, out = argv[:5]
    n = int(argv[5]) if len(argv) > 5 else 50
    out_dir = Path(out)
    ev = json.loads(Path(eval_path).read_text())
    cfg = evaluate.EvalConfig(**ev["config"])
    scans = cfg.scan_list()[:n]
    export.run(
        export.ExportConfig(
            policy_checkpoint=policy, quality_checkpoint=quality, out=str(out_dir / "models")
        )
    )
    sim_toml = evaluate.sim_config_toml(cfg)
    summary = rust_loop.run(US_RUNTIME, sim_toml, out_dir / "models", scans, out_dir / "rust")
    python = ev["policies"][name]["episodes"][:n]
    result = {
        "policy": policy,
        "scans": n,
        **rust_loop.against_python(sim_toml, policy, scans, python, summary),
    }
    common.write_json(out_dir / "rust_eval.json", result)
    agree = result["agreement"]
    print(
        f"{name}: Python {result['python']['success_rate']:.0%}, Rust "
        f"{result['rust']['success_rate']:.0%} on {n} scans; {json.dumps(agree)[:400]}; replay "
        f"max |torch - tract| {result['replay']['max_action_diff_normalised']:.2e} (normalised), "
        f"states off by {result['replay']['max_state_diff_m']:.1e} m; loop latency "
        f"{json.dumps(result['loop_latency'])[:200]}"
    )


if __name__ == "__main__":
    main(sys.argv[1:])
