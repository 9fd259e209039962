"""Demonstrations as a LeRobot dataset (``us-train export-dataset --format lerobot``), written by
``lerobot``'s own ``LeRobotDataset`` (format v3.0 of lerobot 0.4), so that its loader, its
statistics and its training script (``lerobot-train``) take them as they take any dataset.

What each frame holds (one demonstration sample at the log's sample rate):

- ``observation.images.ultrasound``: the B-mode frame, 224 x 224 (or resized, area-averaged,
  to ``image_size``: a vision backbone trained from scratch on a CPU can afford 64 x 64, and
  our own network average-pools to 56 x 56 before its convolutions), the grey level copied
  into three channels (LeRobot's image statistics and vision backbones are per RGB channel);
- ``observation.state``: the reference's state without the image, orientation ``[w,x,y,z]``
  (probe in ``base``) then the wrench ``[fx,fy,fz,tx,ty,tz]`` (N, N m, probe frame);
- ``action``: the demonstrated ``(dP, dO)`` over one sample interval (``base``, m; quaternion
  change);
- ``probe.position`` (m, ``base``) and ``label.acceptable`` (the sonographers' label, 0/1), kept
  out of ``observation.*`` so LeRobot policies do not read them: the reference's policy must
  localise from the image, not from the position.

``lerobot`` pins its own torch and numpy, so it lives in its own venv (``make lerobot``, which
installs ``us_train`` and ``us_py`` there too); this module imports it only when called.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: The one task of every episode (LeRobot datasets carry a natural-language task per frame).
TASK = "Find the right kidney's standard long-axis plane and hold it"
#: LeRobot's robot type of the recordings.
ROBOT_TYPE = "ur5e"
#: Names of ``observation.state``'s entries.
STATE_NAMES = ["qw", "qx", "qy", "qz", "fx", "fy", "fz", "tx", "ty", "tz"]
#: Names of ``action``'s entries.
ACTION_NAMES = ["dpx", "dpy", "dpz", "dow", "dox", "doy", "doz"]
#: The image feature's key.
IMAGE_KEY = "observation.images.ultrasound"


def features(image_size: int = 224, video: bool = False) -> dict[str, dict[str, Any]]:
    """The dataset's feature schema (LeRobot's ``features`` dict)."""
    return {
        IMAGE_KEY: {
            "dtype": "video" if video else "image",
            "shape": (image_size, image_size, 3),
            "names": ["height", "width", "channels"],
        },
        "observation.state": {"dtype": "float32", "shape": (10,), "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": (7,), "names": ACTION_NAMES},
        "probe.position": {"dtype": "float32", "shape": (3,), "names": ["x", "y", "z"]},
        "label.acceptable": {"dtype": "float32", "shape": (1,), "names": ["acceptable"]},
    }


def sample_rate_hz(episodes: Sequence[dict]) -> int:
    """The episodes' common sample rate, Hz (LeRobot needs one integer fps for a dataset)."""
    rates = set()
    for i, ep in enumerate(episodes):
        t = np.asarray(ep["time_ns"], np.int64)
        if len(t) < 2:
            continue
        hz = 1e9 / float(np.median(np.diff(t)))
        if not np.isfinite(hz) or hz <= 0 or abs(hz - round(hz)) > 1e-3 * hz:
            raise ValueError(
                f"episode {i}: sample rate {hz:.4f} Hz from its time stamps; expected a whole "
                "number of samples per second (LeRobot datasets have an integer fps)"
            )
        rates.add(int(round(hz)))
    if len(rates) != 1:
        raise ValueError(
            f"episodes sampled at {sorted(rates)} Hz: expected one rate for one LeRobot dataset"
        )
    return rates.pop()


def resized(image: np.ndarray, size: int) -> np.ndarray:
    """A grey frame (H, W) uint8 at ``size`` x ``size``, area-averaged (as is where it fits)."""
    if image.shape == (size, size):
        return image
    import cv2

    return cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)


def frames(ep: dict, image_size: int | None = None) -> list[dict[str, Any]]:
    """One episode as LeRobot frames (``add_frame``'s dicts), images at ``image_size``."""
    images = np.asarray(ep["images"], np.uint8)
    size = image_size or images.shape[-1]
    state = np.concatenate(
        [np.asarray(ep["orientation"], np.float32), np.asarray(ep["wrench"], np.float32)], axis=1
    )
    out = []
    for k in range(len(images)):
        out.append(
            {
                IMAGE_KEY: np.repeat(resized(images[k], size)[:, :, None], 3, axis=2),
                "observation.state": state[k],
                "action": np.asarray(ep["action"][k], np.float32),
                "probe.position": np.asarray(ep["position"][k], np.float32),
                "label.acceptable": np.asarray([ep["label"][k]], np.float32),
                "task": TASK,
            }
        )
    return out


def write_lerobot(
    episodes: Sequence[dict],
    root: str | Path,
    repo_id: str = "us/kidney-scan",
    video: bool = False,
    image_size: int | None = None,
) -> Path:
    """Writes ``episodes`` (``load_episodes``' dicts) as a LeRobot dataset at ``root`` (which
    must not exist yet), frames resized to ``image_size`` (None: as recorded); returns ``root``."""
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except ImportError as e:
        raise ImportError(
            "us-train export-dataset --format lerobot needs the `lerobot` package, which pins its "
            "own torch: run it from the LeRobot venv (`make lerobot`, then "
            ".venv-lerobot/bin/us-train export-dataset ...)"
        ) from e
    if not episodes:
        raise ValueError("write_lerobot: no episodes")
    root = Path(root)
    if root.exists():
        raise FileExistsError(f"{root} exists: expected a new directory for the LeRobot dataset")
    if image_size is not None and not 8 <= image_size <= 1024:
        raise ValueError(f"image_size = {image_size}: expected 8..1024 pixels (or None)")
    size = image_size or int(np.asarray(episodes[0]["images"]).shape[-1])
    ds = LeRobotDataset.create(
        repo_id=repo_id,
        fps=sample_rate_hz(episodes),
        features=features(size, video),
        image_writer_threads=2,
        root=root,
        robot_type=ROBOT_TYPE,
        use_videos=video,
    )
    from tqdm import tqdm

    for ep in tqdm(episodes, desc="lerobot export", mininterval=1.0):
        for frame in frames(ep, size):
            ds.add_frame(frame)
        ds.save_episode()
    ds.finalize()
    return root


def main(argv: list[str] | None = None) -> Path:
    """Entry point of ``us-train export-dataset``."""
    p = argparse.ArgumentParser(
        prog="us-train export-dataset",
        description="Write demonstrations (MCAP logs, .npz episodes or directories) in another "
        "dataset format.",
    )
    p.add_argument("data", nargs="+", help="MCAP logs, .npz episodes or directories of them")
    p.add_argument("--format", choices=["lerobot"], default="lerobot", help="(default lerobot)")
    p.add_argument("--out", required=True, help="new directory that receives the dataset")
    p.add_argument("--repo-id", default="us/kidney-scan", help="the dataset's repo_id")
    p.add_argument(
        "--video", action="store_true",
        help="frames as AV1 video (lossy) instead of PNG images (lossless, the default)",
    )  # fmt: skip
    p.add_argument(
        "--image-size", type=int, default=None,
        help="resize frames to this many pixels square (area-averaged; default: as recorded)",
    )  # fmt: skip
    a = p.parse_args(argv)
    from us_train.data import load_episodes

    root = write_lerobot(load_episodes(a.data), a.out, a.repo_id, a.video, a.image_size)
    print(root)
    return root
