"""The reference setup's video path: capture-card frames -> 224x224 grayscale, ingest, MP4 out.

The reference system grabbed the ultrasound machine's video output with a USB capture card
(640x480 BGR frames) and cropped the image region to 224x224 grayscale for learning
(shared/reference/deng2021-method.md, "Their setup"). :func:`preprocess_frame` is that one
step, used everywhere a frame enters the dataset.

``us-train ingest VIDEO --out DIR`` turns a recorded video plus a CSV beside it
(``VIDEO`` with the suffix ``.csv``) into one ``.npz`` episode with the ``us_py.read_log`` keys.
The CSV has a header row and these columns (extra columns are ignored, order is free):

    time_s               time of the pose/force sample, s, on the video's clock (frame i at i/fps)
    px, py, pz           probe position in base, m
    qw, qx, qy, qz       probe orientation in base, unit quaternion
    fx, fy, fz, tx, ty, tz   wrench on the probe in ft_sensor, N and N m
    label                optional: 1 = acceptable standard plane, 0 = not (default 0)

Pose and wrench are interpolated to each frame's time (linear; quaternions by normalised
linear interpolation with sign continuity, then w >= 0). Frames outside the CSV's time span
are dropped. The action of sample i is (P[i+1] - P[i], O[i+1] - O[i]); the last sample's
action is zero (the scan ended there).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from us_train.data.dataset import save_episode_npz

#: Capture-card frame size of the reference setup, (width, height).
CAPTURE_SIZE = (640, 480)
#: Side of the learning image.
OUT_SIZE = 224
#: Default region of interest (x, y, width, height) of a 640x480 frame: the centred square
#: under the machine's status bar where a typical console draws the B-mode sector.
DEFAULT_ROI = (120, 40, 400, 400)

CSV_COLUMNS = ["time_s", "px", "py", "pz", "qw", "qx", "qy", "qz"] + [
    "fx", "fy", "fz", "tx", "ty", "tz"
]  # fmt: skip


def preprocess_frame(
    frame: np.ndarray, roi: tuple[int, int, int, int] = DEFAULT_ROI, size: int = OUT_SIZE
) -> np.ndarray:
    """640x480 BGR (or gray) capture frame -> crop ``roi`` (x, y, w, h) -> uint8 (size, size)."""
    if (
        frame.dtype != np.uint8
        or frame.ndim not in (2, 3)
        or (frame.ndim == 3 and frame.shape[2] not in (1, 3))
    ):
        raise ValueError(
            f"preprocess_frame: expected a uint8 (H, W, 3) BGR or (H, W) frame, got "
            f"{frame.dtype} {frame.shape}"
        )
    x, y, w, h = (int(v) for v in roi)
    fh, fw = frame.shape[:2]
    if w <= 0 or h <= 0 or x < 0 or y < 0 or x + w > fw or y + h > fh:
        raise ValueError(
            f"preprocess_frame: roi (x={x}, y={y}, w={w}, h={h}) does not fit in a {fw}x{fh} frame"
        )
    crop = frame[y : y + h, x : x + w]
    if crop.ndim == 3:
        crop = crop[:, :, 0] if crop.shape[2] == 1 else cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY)
    # INTER_AREA averages the pixels it merges, so downscaling does not alias the speckle.
    return cv2.resize(crop, (size, size), interpolation=cv2.INTER_AREA)


def read_pose_csv(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Columns of a pose/force CSV (see the module docs) as float arrays, sorted by time."""
    p = Path(path)
    with p.open(newline="") as f:
        reader = csv.DictReader(f)
        header = reader.fieldnames or []
        missing = [c for c in CSV_COLUMNS if c not in header]
        if missing:
            raise ValueError(f"{p}: missing CSV columns {missing}; expected {CSV_COLUMNS}")
        rows = list(reader)
    if len(rows) < 2:
        raise ValueError(f"{p}: need at least 2 rows of pose/force samples, got {len(rows)}")
    cols = CSV_COLUMNS + (["label"] if "label" in header else [])
    try:
        data = {c: np.array([float(r[c]) for r in rows]) for c in cols}
    except ValueError as e:
        raise ValueError(f"{p}: non-numeric value in the CSV ({e})") from e
    order = np.argsort(data["time_s"], kind="stable")
    return {k: v[order] for k, v in data.items()}


def _interp_quat(t: np.ndarray, ts: np.ndarray, q: np.ndarray) -> np.ndarray:
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    for i in range(1, len(q)):  # sign continuity, so interpolation takes the short way
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    out = np.stack([np.interp(t, ts, q[:, j]) for j in range(4)], axis=1)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    out[out[:, 0] < 0] *= -1.0
    return out


def quaternion_deltas(orientation: np.ndarray) -> np.ndarray:
    """``dO[i] = O[i+1] - O[i]`` with ``O[i+1]`` first put in ``O[i]``'s hemisphere.

    Same rule as the Rust side (``us_core::quat::delta``): near ``w = 0`` the ``w >= 0``
    convention flips whole quaternions between samples, which a raw difference would turn
    into a jump of norm ~2 instead of the small turn it is.
    """
    a, b = orientation[:-1], orientation[1:]
    sign = np.where(np.sum(a * b, axis=1, keepdims=True) < 0.0, -1.0, 1.0)
    return sign * b - a


def ingest_video(
    video_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    csv_path: str | os.PathLike | None = None,
    roi: tuple[int, int, int, int] = DEFAULT_ROI,
) -> Path:
    """Recorded video + pose/force CSV -> ``out_dir/<stem>.npz`` episode; returns its path."""
    vp = Path(video_path)
    cp = Path(csv_path) if csv_path is not None else vp.with_suffix(".csv")
    if not vp.is_file():
        raise FileNotFoundError(f"video {vp} does not exist")
    if not cp.is_file():
        raise FileNotFoundError(f"pose/force CSV {cp} does not exist (expected beside the video)")
    table = read_pose_csv(cp)
    cap = cv2.VideoCapture(str(vp))
    if not cap.isOpened():
        raise ValueError(f"OpenCV cannot open video {vp}")
    fps = cap.get(cv2.CAP_PROP_FPS)
    if not fps or fps <= 0:
        raise ValueError(f"video {vp} reports no frame rate")
    frames, times = [], []
    i = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        t = i / fps
        if table["time_s"][0] <= t <= table["time_s"][-1]:
            frames.append(preprocess_frame(frame, roi))
            times.append(t)
        i += 1
    cap.release()
    if len(frames) < 2:
        raise ValueError(
            f"{vp}: {len(frames)} of {i} frames fall inside the CSV's time span "
            f"[{table['time_s'][0]}, {table['time_s'][-1]}] s; need at least 2"
        )
    t = np.array(times)
    ts = table["time_s"]
    position = np.stack([np.interp(t, ts, table[c]) for c in ("px", "py", "pz")], axis=1)
    q = np.stack([table[c] for c in ("qw", "qx", "qy", "qz")], axis=1)
    orientation = _interp_quat(t, ts, q)
    wrench = np.stack(
        [np.interp(t, ts, table[c]) for c in ("fx", "fy", "fz", "tx", "ty", "tz")], axis=1
    )
    action = np.zeros((len(t), 7))
    action[:-1, :3] = np.diff(position, axis=0)
    action[:-1, 3:] = quaternion_deltas(orientation)
    if "label" in table:
        # A label is a state property: take the nearest CSV row, never interpolate it.
        hi = np.clip(np.searchsorted(ts, t), 1, len(ts) - 1)
        nearest = np.where(t - ts[hi - 1] <= ts[hi] - t, hi - 1, hi)
        label = (table["label"][nearest] > 0.5).astype(np.uint8)
    else:
        label = np.zeros(len(t), np.uint8)
    episode = {
        "images": np.stack(frames),
        "orientation": orientation,
        "wrench": wrench,
        "position": position,
        "action": action,
        "label": label,
        "time_ns": np.round(t * 1e9).astype(np.int64),
        "joints": np.full((len(t), 6), np.nan),
        "phantom_seed": -1,
    }
    return save_episode_npz(Path(out_dir) / f"{vp.stem}.npz", episode)


@dataclass
class Mp4Writer:
    """Writes grayscale or BGR frames to an MP4 (OpenCV ``mp4v``), optionally with a caption."""

    path: str | os.PathLike
    fps: float = 10.0
    _writer: cv2.VideoWriter | None = None
    _size: tuple[int, int] | None = None

    def write(self, frame: np.ndarray, caption: str | None = None) -> None:
        """Appends one frame (uint8 (H, W) or (H, W, 3)); every frame must have the same size."""
        if frame.dtype != np.uint8 or frame.ndim not in (2, 3):
            raise ValueError(f"Mp4Writer: expected a uint8 frame, got {frame.dtype} {frame.shape}")
        bgr = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 else frame.copy()
        size = (bgr.shape[1], bgr.shape[0])
        if self._writer is None:
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            self._writer = cv2.VideoWriter(
                str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, size
            )
            if not self._writer.isOpened():
                raise OSError(f"OpenCV cannot open {self.path} for writing (mp4v)")
            self._size = size
        elif size != self._size:
            raise ValueError(f"Mp4Writer: frame size {size} differs from the first {self._size}")
        if caption:
            cv2.putText(bgr, caption, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 255, 255), 1)
        self._writer.write(bgr)

    def close(self) -> None:
        """Finishes the file."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None

    def __enter__(self) -> Mp4Writer:
        """Context manager: closes the file on exit."""
        return self

    def __exit__(self, *exc) -> None:
        """Finishes the file."""
        self.close()


def write_mp4(
    path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float = 10.0, captions=None
) -> Path:
    """Writes ``frames`` (uint8) to ``path`` as MP4 and returns the path."""
    captions = list(captions) if captions is not None else None
    with Mp4Writer(path, fps) as w:
        for i, f in enumerate(frames):
            w.write(f, captions[i] if captions else None)
    return Path(path)
