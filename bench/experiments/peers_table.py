"""Collects the peer benchmark of ``peers.sh`` for the report and the README:
``python peers_table.py EVAL_JSON TIMINGS_JSON ACT_TIME_TXT OUT_JSON`` writes each policy's
summary on the held-out scans, its paired test against the reference's behaviour cloning
(``pre-trained``) and its training wall time (``us_train.report`` shows it as an experiment).
``python peers_table.py --add EVAL_JSON NAME TIME_TXT OUT_JSON`` adds (or replaces) the row of
policy NAME from another evaluation of the same scans, paired against that evaluation's own
``pre-trained`` policy (``peers_diffusion.sh``)."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

#: Training wall time of each row's policy, by where it is measured: the demo's stage timings
#: (the reference's rows) or the peer's own log.
DEMO_STAGES = {"pre-trained": ("bc",), "optimized": ("bc", "post_opt")}


def wall_s(time_txt: Path) -> float | None:
    """Elapsed wall time from GNU time's ``-v`` report, s."""
    if not time_txt.exists():
        return None
    m = re.search(r"Elapsed \(wall clock\) time.*: (?:(\d+):)?(\d+):([\d.]+)", time_txt.read_text())
    if not m:
        return None
    h, mnt, sec = (float(g) if g else 0.0 for g in m.groups())
    return 3600 * h + 60 * mnt + sec


def row_of(ev: dict, name: str, train_s: float | None) -> dict:
    """The table row of policy ``name`` of evaluation ``ev``."""
    s = ev["policies"][name]["summary"]
    pair = ev["pairs"].get(f"pre-trained vs {name}")
    keys = ("success_rate", "success_ci95", "overshoot_rate", "median_final_distance_m",
            "median_final_angle_rad", "failures")  # fmt: skip
    return {
        "policy": name,
        "scans": s["episodes"],
        **{k: s[k] for k in keys},
        "train_wall_s": train_s,
        "vs_pre_trained": None if pair is None else pair["mcnemar"],
    }


def add(argv: list[str]) -> None:
    """``--add EVAL_JSON NAME TIME_TXT OUT_JSON``."""
    ev = json.loads(Path(argv[0]).read_text())
    name, out = argv[1], Path(argv[3])
    table = json.loads(out.read_text())
    cfg = ev["config"]
    if (cfg.get("phantom_seed_start"), cfg.get("start_seed")) != (
        table["phantom_seed_start"],
        table["start_seed"],
    ):
        raise SystemExit(f"{argv[0]}: not the table's scans (phantom seeds, start seed)")
    row = row_of(ev, name, wall_s(Path(argv[2])))
    bc = ev["policies"]["pre-trained"]["summary"]
    # Paired against the behaviour-cloned policy of its own evaluation, which may be another
    # run's than the table's first row: say which.
    row["paired_pre_trained"] = {
        "checkpoint": ev["policies"]["pre-trained"]["checkpoint"],
        "success_rate": bc["success_rate"],
    }
    table["rows"] = [r for r in table["rows"] if r["policy"] != name] + [row]
    out.write_text(json.dumps(table, indent=2) + "\n")
    lo, hi = row["success_ci95"]
    print(f"{name}: {row['success_rate']:.1%} [{lo:.1%}-{hi:.1%}] of {row['scans']}")


def main(argv: list[str]) -> None:
    """Entry point."""
    if argv and argv[0] == "--add":
        add(argv[1:])
        return
    ev = json.loads(Path(argv[0]).read_text())
    stages = json.loads(Path(argv[1]).read_text()).get("stages", {})
    act_s = wall_s(Path(argv[2]))
    dagger_s = None
    dagger_log = Path(argv[0]).parents[1] / "dagger_matched_time.txt"
    if dagger_log.exists():
        dagger_s = wall_s(dagger_log)
    rows = []
    for name in ev["policies"]:
        if name in DEMO_STAGES:
            train_s = sum(float(stages.get(k, 0.0)) for k in DEMO_STAGES[name])
        elif name.startswith("act"):
            train_s = act_s
        elif name.startswith("dagger"):
            # DAgger fine-tunes the behaviour-cloned policy: its time adds to that one's.
            train_s = None if dagger_s is None else float(stages.get("bc", 0.0)) + dagger_s
        else:
            train_s = None
        rows.append(row_of(ev, name, train_s))
    cfg = ev["config"]
    out = {
        "source": "bench/experiments/peers.sh",
        "phantom_seed_start": cfg.get("phantom_seed_start"),
        "start_seed": cfg.get("start_seed"),
        "rows": rows,
    }
    Path(argv[3]).write_text(json.dumps(out, indent=2) + "\n")
    for r in rows:
        lo, hi = r["success_ci95"]
        print(f"{r['policy']}: {r['success_rate']:.1%} [{lo:.1%}-{hi:.1%}] of {r['scans']}")


if __name__ == "__main__":
    main(sys.argv[1:])
