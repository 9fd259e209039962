"""The reference setup's video path: crop/resize, ingest of video + CSV, MP4 writing."""

from __future__ import annotations

import csv

import cv2
import numpy as np
import pytest

from us_train.cli import main as cli_main
from us_train.data import load_episodes, preprocess_frame, write_mp4
from us_train.data.video import CSV_COLUMNS, DEFAULT_ROI, quaternion_deltas


def _frame(value: int) -> np.ndarray:
    """640x480 BGR frame: pure blue outside the ROI, a left/right split of grey inside."""
    f = np.zeros((480, 640, 3), np.uint8)
    f[:, :] = (255, 0, 0)
    x, y, w, h = DEFAULT_ROI
    f[y : y + h, x : x + w // 2] = value
    f[y : y + h, x + w // 2 : x + w] = 255 - value
    return f


def test_preprocess_crops_the_roi_to_224_grayscale():
    out = preprocess_frame(_frame(200))
    assert out.shape == (224, 224) and out.dtype == np.uint8
    # Left half of the ROI is grey 200, right half 55; no blue from outside the ROI leaks in.
    assert np.all(out[:, :110] == 200) and np.all(out[:, 114:] == 55)
    blue_gray = cv2.cvtColor(np.uint8([[[255, 0, 0]]]), cv2.COLOR_BGR2GRAY)[0, 0]
    assert blue_gray not in np.unique(out)
    whole = preprocess_frame(_frame(200), roi=(0, 0, 640, 480))
    assert whole[0, 0] == blue_gray  # BT.601 luma of pure blue, 29


def test_preprocess_rejects_bad_input():
    with pytest.raises(ValueError, match="does not fit"):
        preprocess_frame(_frame(0), roi=(500, 0, 400, 400))
    with pytest.raises(ValueError, match="uint8"):
        preprocess_frame(np.zeros((480, 640, 3), np.float32))


def test_ingest_video_and_csv_into_an_episode(tmp_path):
    fps, n = 10.0, 20
    video = tmp_path / "scan01.mp4"
    write_mp4(video, [_frame(10 * i) for i in range(n)], fps=fps)
    rows = []
    for k in range(41):  # 0..2 s at 20 Hz: the CSV is denser than the video
        t = k * 0.05
        theta = 0.2 * t  # rotation about z, 0.2 rad/s
        rows.append(
            [t, 0.3 + 0.01 * t, -0.1, 0.2 - 0.002 * t, np.cos(theta / 2), 0, 0, np.sin(theta / 2)]
            + [0.1, 0.2, 8.0 + t, 0.0, 0.01, 0.0]
            + [int(t >= 1.0)]
        )
    with (tmp_path / "scan01.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS + ["label"])
        w.writerows(rows)
    assert cli_main(["ingest", str(video), "--out", str(tmp_path / "ds")]) == 0
    (ep,) = load_episodes(tmp_path / "ds" / "scan01.npz")
    assert ep["images"].shape == (n, 224, 224)
    t = np.arange(n) / fps
    np.testing.assert_array_equal(ep["time_ns"], np.round(t * 1e9).astype(np.int64))
    np.testing.assert_allclose(ep["position"][:, 0], 0.3 + 0.01 * t, atol=1e-12)
    np.testing.assert_allclose(ep["wrench"][:, 2], 8.0 + t, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(ep["orientation"], axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(ep["orientation"][:, 3], np.sin(0.1 * t), atol=1e-4)
    assert np.all(ep["orientation"][:, 0] >= 0)
    np.testing.assert_allclose(ep["action"][:-1, :3], np.diff(ep["position"], axis=0))
    np.testing.assert_allclose(ep["action"][:-1, 3:], quaternion_deltas(ep["orientation"]))
    assert np.all(ep["action"][-1] == 0)
    np.testing.assert_array_equal(ep["label"], (t >= 1.0 - 1e-9).astype(np.uint8))
    # Lossy mp4v, but the left half of frame i is still about 10 i grey levels.
    assert abs(int(ep["images"][15, 112, 40]) - 150) < 12


def test_ingest_names_missing_csv_columns(tmp_path):
    video = tmp_path / "v.mp4"
    write_mp4(video, [_frame(0)] * 3)
    (tmp_path / "v.csv").write_text("time_s,px\n0,0\n1,1\n")
    from us_train.data import ingest_video

    with pytest.raises(ValueError, match="missing CSV columns"):
        ingest_video(video, tmp_path / "out")


def test_mp4_writer_output_reads_back(tmp_path):
    frames = [np.full((224, 224), 16 * i, np.uint8) for i in range(8)]
    path = write_mp4(tmp_path / "scan.mp4", frames, fps=2.0, captions=[f"q={i}" for i in range(8)])
    cap = cv2.VideoCapture(str(path))
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(2.0)
    count = 0
    while cap.read()[0]:
        count += 1
    assert count == 8
