"""Runs every benchmark of the project and writes bench/results.json.

Each benchmark is a command that prints, as its last line of stdout, a JSON
list of figures: {"name", "value", "unit", optional "baseline": {"name",
"value", "unit"}, optional "ratio", optional "note"}. This script only runs
them and merges their figures; the measuring is done by the benchmarks. Given benchmark
names (``collect.py log train``) it reruns only those and keeps the other figures.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def cargo_example(package: str, example: str) -> list[str]:
    """The command running a release build of one crate's benchmark example with --json."""
    return ["cargo", "run", "-q", "--release", "-p", package, "--example", example, "--", "--json"]


# (name, command) pairs; Rust benchmarks are release builds of examples.
BENCHMARKS: list[tuple[str, list[str]]] = [
    ("kinematics", cargo_example("us_core", "bench_kinematics")),
    ("render", cargo_example("us_sim", "bench_render")),
    ("contact", cargo_example("us_sim", "bench_contact")),
    ("env", cargo_example("us_sim", "bench_env")),
    ("log", cargo_example("us_log", "bench_log")),
    ("record", cargo_example("us_record", "bench_record")),
    ("ipc", cargo_example("us_runtime", "bench_ipc")),
    # A correctness soak, not a speed figure: the dev profile (our crates at opt-level 3,
    # as `make test` builds them) spares a release build of the world.
    (
        "force_soak",
        ["cargo", "run", "-q", "-p", "us_sim", "--example", "soak_force_limit", "--", "--json"],
    ),
    ("train", [sys.executable, "python/train/scripts/bench_train.py", "--json"]),
    ("infer", [sys.executable, "python/train/scripts/bench_infer.py", "--json"]),
    ("loop", [sys.executable, "python/train/scripts/bench_loop.py", "--json"]),
]


def main() -> int:
    only = set(sys.argv[1:])
    figures: list[dict] = []
    failures: list[str] = []
    for name, cmd in BENCHMARKS:
        if only and name not in only:
            continue
        print(f"[bench] {name}: {' '.join(cmd)}", flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if proc.returncode != 0:
            failures.append(name)
            print(proc.stderr[-4000:], file=sys.stderr)
            continue
        lines = [ln for ln in proc.stdout.strip().splitlines() if ln.strip()]
        try:
            got = json.loads(lines[-1])
        except (IndexError, json.JSONDecodeError):
            failures.append(name)
            print(f"[bench] {name}: last stdout line is not JSON", file=sys.stderr)
            continue
        for fig in got if isinstance(got, list) else [got]:
            fig.setdefault("benchmark", name)
            figures.append(fig)
            value = fig.get("value")
            shown = f"{value:.4g}" if isinstance(value, (int, float)) else json.dumps(value)
            print(f"    {fig.get('name')}: {shown} {fig.get('unit', '')}")
        print(f"    ({time.perf_counter() - t0:.1f} s)")
    path = ROOT / "bench" / "results.json"
    if only and path.exists():
        # A partial rerun replaces the figures of the benchmarks it ran and keeps the rest.
        kept = [
            f for f in json.loads(path.read_text())["figures"] if f.get("benchmark") not in only
        ]
        figures = kept + figures
    out = {
        "machine": {"platform": platform.platform(), "python": platform.python_version()},
        "figures": figures,
        "failed": failures,
    }
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"[bench] wrote {path} ({len(figures)} figures, {len(failures)} failed)")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
