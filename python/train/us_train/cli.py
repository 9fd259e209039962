"""``us-train``: bc | quality | post-opt | dagger | eval | export | export-dataset | ingest (one
per step)."""

from __future__ import annotations

import argparse
import sys

COMMANDS = {
    "bc": ("us_train.train.bc", "behaviour cloning (MSE on demonstrated actions)"),
    "quality": ("us_train.train.quality", "state-quality head on the frozen front network"),
    "post-opt": ("us_train.train.post_opt", "post-optimization with guided explorations"),
    "dagger": ("us_train.train.dagger", "DAgger: the policy scans, a teacher labels its states"),
    "eval": ("us_train.train.eval", "closed-loop evaluation on held-out phantoms"),
    "export": ("us_train.train.export", "ONNX export of policy and quality, checked"),
    "export-dataset": ("us_train.data.lerobot", "demonstrations as a LeRobot dataset"),
    "ingest": ("us_train.cli", "recorded video + pose/force CSV -> .npz episode"),
}


def ingest_main(argv: list[str]) -> list[str]:
    """``us-train ingest VIDEO [VIDEO ...] --out DIR [--roi X Y W H]``."""
    from us_train.data.video import DEFAULT_ROI, ingest_video

    p = argparse.ArgumentParser(
        prog="us-train ingest",
        description="Turn recorded ultrasound videos (each with VIDEO.csv beside it: time_s, "
        "px,py,pz, qw,qx,qy,qz, fx,fy,fz,tx,ty,tz[, label]) into .npz episodes.",
    )
    p.add_argument("videos", nargs="+", help="video files (anything OpenCV reads)")
    p.add_argument("--out", required=True, help="directory that receives <stem>.npz")
    p.add_argument(
        "--roi", type=int, nargs=4, metavar=("X", "Y", "W", "H"), default=list(DEFAULT_ROI),
        help=f"crop of each frame before resizing to 224x224 (default {DEFAULT_ROI})",
    )  # fmt: skip
    a = p.parse_args(argv)
    written = []
    for v in a.videos:
        path = ingest_video(v, a.out, roi=tuple(a.roi))
        print(path)
        written.append(str(path))
    return written


def main(argv: list[str] | None = None) -> int:
    """Dispatches to the subcommand's own ``main``."""
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: us-train {" + "|".join(COMMANDS) + "} [options]\n")
        for name, (_, helptext) in COMMANDS.items():
            print(f"  {name:14s} {helptext}")
        return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    if cmd not in COMMANDS:
        print(
            f"us-train: unknown command {cmd!r}; expected one of {list(COMMANDS)}", file=sys.stderr
        )
        return 2
    if cmd == "ingest":
        ingest_main(rest)
        return 0
    import importlib

    importlib.import_module(COMMANDS[cmd][0]).main(rest)
    return 0


if __name__ == "__main__":
    sys.exit(main())
