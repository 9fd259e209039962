"""Our demonstrations in LeRobot's own tools (issue #17 item 1): `us-train export-dataset
--format lerobot` on a small recording by the real simulator, loaded by `lerobot`'s
`LeRobotDataset`, trained on by its `lerobot-train` script (ACT and Diffusion Policy), and the
trained peers run in our evaluation.

`lerobot` pins its own torch, so these tests run in its venv (`make test-lerobot`); in the
main venv they are skipped."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

lerobot_dataset = pytest.importorskip("lerobot.datasets.lerobot_dataset")

import us_py  # noqa: E402
from us_train.data import lerobot as export  # noqa: E402
from us_train.data import load_episodes  # noqa: E402

#: 5 s scans (50 samples at 10 Hz), as the main tests' recordings.
SHORT_SCANS = "[sim]\nmax_episode_s = 5.0\n"
OFFLINE = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1"}


def export_cli(log: str, root: Path, *extra: str) -> None:
    """``us-train export-dataset LOG --out ROOT [extra]`` as a user runs it."""
    cmd = [sys.executable, "-m", "us_train.cli", "export-dataset", log, "--out", str(root)]
    out = subprocess.run([*cmd, *extra], env=OFFLINE, capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr[-2000:]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    d = tmp_path_factory.mktemp("lerobot")
    return us_py.record_demos(str(d / "demos.mcap"), 3, SHORT_SCANS, 0)


@pytest.fixture(scope="module")
def exported(recording):
    root = Path(recording).parent / "dataset"
    export_cli(recording, root)
    return load_episodes(recording), root


@pytest.fixture(scope="module")
def exported_small(recording):
    """The same demonstrations with 64 x 64 frames, what the peers train on here."""
    root = Path(recording).parent / "dataset64"
    export_cli(recording, root, "--image-size", "64")
    return load_episodes(recording), root


def test_a_resized_export_holds_the_area_averaged_frames(exported_small):
    import cv2

    episodes, root = exported_small
    ds = lerobot_dataset.LeRobotDataset("us/kidney-scan", root=root)
    assert tuple(ds.meta.features[export.IMAGE_KEY]["shape"]) == (64, 64, 3)
    img = ds[3][export.IMAGE_KEY].numpy()
    want = cv2.resize(episodes[0]["images"][3], (64, 64), interpolation=cv2.INTER_AREA)
    assert img.shape == (3, 64, 64)
    np.testing.assert_array_equal(np.rint(img[1] * 255).astype(np.uint8), want)


def test_lerobot_loads_the_demonstrations_as_they_were_recorded(exported):
    episodes, root = exported
    ds = lerobot_dataset.LeRobotDataset("us/kidney-scan", root=root)
    assert ds.meta.total_episodes == len(episodes)
    assert len(ds) == sum(len(e["images"]) for e in episodes)
    assert ds.fps == 10
    assert ds.meta.robot_type == export.ROBOT_TYPE
    # Frame k of episode 1, field by field (images lossless as PNG, in [0, 1] channel-first).
    first = len(episodes[0]["images"])
    ep = episodes[1]
    for k in (0, len(ep["images"]) - 1):
        item = ds[first + k]
        assert int(item["episode_index"]) == 1 and int(item["frame_index"]) == k
        img = item[export.IMAGE_KEY].numpy()
        assert img.shape == (3, 224, 224)
        for c in range(3):
            np.testing.assert_array_equal(np.rint(img[c] * 255).astype(np.uint8), ep["images"][k])
        want_state = np.concatenate([ep["orientation"][k], ep["wrench"][k]]).astype(np.float32)
        np.testing.assert_array_equal(item["observation.state"].numpy(), want_state)
        np.testing.assert_array_equal(item["action"].numpy(), ep["action"][k].astype(np.float32))
        np.testing.assert_array_equal(
            item["probe.position"].numpy(), ep["position"][k].astype(np.float32)
        )
        assert float(item["label.acceptable"]) == float(ep["label"][k])
        assert item["task"] == export.TASK
        assert float(item["timestamp"]) == pytest.approx(k / 10)
    # LeRobot's own statistics, which its policies normalise with.
    stats = ds.meta.stats
    actions = np.concatenate([e["action"] for e in episodes]).astype(np.float32)
    np.testing.assert_allclose(stats["action"]["mean"], actions.mean(0), rtol=1e-4, atol=1e-7)
    assert stats[export.IMAGE_KEY]["mean"].shape == (3, 1, 1)
    # Position and label stay out of what a LeRobot policy reads.
    from lerobot.datasets.utils import dataset_to_policy_features

    inputs = set(dataset_to_policy_features(ds.meta.features))
    assert {export.IMAGE_KEY, "observation.state", "action"} <= inputs
    assert "probe.position" not in inputs and "label.acceptable" not in inputs


#: Small peers trained from scratch (no pretrained backbone can be downloaded here): the
#: arguments `lerobot-train` gets for each policy type beyond the common ones.
PEERS = {
    "act": [
        "--policy.dim_model=64", "--policy.dim_feedforward=128", "--policy.n_heads=2",
        "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1", "--policy.chunk_size=5",
        "--policy.n_action_steps=5", "--policy.use_vae=false",
    ],
    "diffusion": [
        "--policy.down_dims=[32,64]", "--policy.horizon=8", "--policy.n_action_steps=1",
        "--policy.crop_shape=[56,56]", "--policy.num_inference_steps=4",
        "--policy.use_group_norm=true",
    ],
}  # fmt: skip


@pytest.fixture(scope="module", params=sorted(PEERS))
def peer_run(request, exported_small, tmp_path_factory):
    """A small peer of each type trained by `lerobot-train` on 64 x 64 frames: (type, output
    directory, log)."""
    _, root = exported_small
    out = tmp_path_factory.mktemp(request.param) / "run"
    cmd = [
        str(Path(sys.executable).with_name("lerobot-train")),
        "--dataset.repo_id=us/kidney-scan", f"--dataset.root={root}",
        f"--policy.type={request.param}", "--policy.device=cpu", "--policy.push_to_hub=false",
        "--policy.pretrained_backbone_weights=null", *PEERS[request.param],
        "--steps=2", "--batch_size=2", "--num_workers=0", "--log_freq=1", "--save_freq=2",
        "--eval_freq=0", "--wandb.enable=false", f"--output_dir={out}",
    ]  # fmt: skip
    res = subprocess.run(cmd, env=OFFLINE, capture_output=True, text=True, check=False)
    assert res.returncode == 0, (res.stdout + res.stderr)[-3000:]
    return request.param, out, res.stdout + res.stderr


def test_lerobot_train_runs_on_the_dataset(peer_run):
    _, out, log = peer_run
    assert "step:2" in log and "loss:" in log
    assert (out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()


def test_a_lerobot_policy_scans_in_our_evaluation(peer_run, tmp_path):
    # The peer runs through `us-train eval` on held-out scans, like our own policies.
    from us_train import common
    from us_train.policies.deng import DengConfig, DengPolicy
    from us_train.policies.lerobot_peer import is_checkpoint
    from us_train.train import eval as evaluation

    kind, out, _ = peer_run
    ckpt = out / "checkpoints" / "last" / "pretrained_model"
    assert is_checkpoint(ckpt) and not is_checkpoint(tmp_path)
    common.save_model(tmp_path / "q", DengPolicy(DengConfig.tiny()), {"kind": "test"})
    res = evaluation.run(
        evaluation.EvalConfig(
            policies={kind: str(ckpt)}, quality_checkpoint=str(tmp_path / "q"), scans=2,
            max_steps=3, num_envs=2, video_scans=0, device="cpu", out=str(tmp_path / "eval"),
        )
    )  # fmt: skip
    eps = res["policies"][kind]["episodes"]
    assert len(eps) == 2 and all(e["steps"] == 3 for e in eps)
    actions = np.asarray([e["action_trace"] for e in eps])
    assert actions.shape == (2, 3, 7) and np.isfinite(actions).all()
    # Two scans, two images: the peer reads what it is shown (224 x 224 frames resized to the
    # 64 x 64 it was trained on).
    assert np.abs(actions[0, 0] - actions[1, 0]).max() > 0


def test_export_refuses_what_lerobot_cannot_hold(tmp_path):
    with pytest.raises(ValueError, match="whole number"):
        export.sample_rate_hz([{"time_ns": np.array([0, 130_000_000, 260_000_000])}])
    with pytest.raises(ValueError, match="one rate"):
        export.sample_rate_hz(
            [{"time_ns": np.arange(3) * 100_000_000}, {"time_ns": np.arange(3) * 50_000_000}]
        )
    (tmp_path / "taken").mkdir()
    with pytest.raises(ValueError, match="image_size"):
        export.write_lerobot(
            [{"images": np.zeros((1, 224, 224), np.uint8)}], tmp_path / "n", image_size=4
        )
    with pytest.raises(FileExistsError, match="taken"):
        export.write_lerobot([{"images": np.zeros((1, 224, 224), np.uint8)}], tmp_path / "taken")
