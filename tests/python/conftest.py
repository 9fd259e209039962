"""Shared fixtures of the Python tests: small CPU budgets and small real datasets."""

from __future__ import annotations

import os

# Idle OpenMP workers sleep instead of spinning: with the cores shared (cargo building beside
# pytest), spinning workers made training ~10x slower here.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

from us_train.data import save_episode_npz  # noqa: E402

# Two cores on CI: keep torch from oversubscribing them.
torch.set_num_threads(2)

_YY, _XX = np.mgrid[0:224, 0:224]


def synthetic_episode(seed: int, n: int = 60) -> dict:
    """A scan whose image shows a bright blob displaced by the probe's offset from the target.

    The probe starts in an annulus 1-3 cm around the target (as in the reference task) and
    the hand moves it 3.5 % of the way to the target per sample (plus tremor), so the
    action (P[i+1] - P[i], O[i+1] - O[i]) is a function of the image that a network can
    learn; states within 4 mm are labelled acceptable (about a quarter). Used where the
    training code, not the simulator, is under test.
    """
    rng = np.random.default_rng(seed)
    angle, radius = rng.uniform(0, 2 * np.pi), rng.uniform(0.01, 0.03)
    p = radius * np.array([np.cos(angle), np.sin(angle)])
    keys = ("images", "orientation", "wrench", "position", "action", "label", "time_ns")
    ep: dict[str, list] = {k: [] for k in keys}

    def quat(p):
        q = np.array([1.0, 0.01 * p[0], 0.01 * p[1], 0.0])
        return q / np.linalg.norm(q)

    for i in range(n):
        step = -0.035 * p + rng.normal(0, 1e-4, 2)
        a = np.zeros(7)
        a[:2] = step
        a[3:] = quat(p + step) - quat(p)
        cx, cy = 112 + p[0] * 3000, 112 + p[1] * 3000
        img = 30 + 150 * np.exp(-((_XX - cx) ** 2 + (_YY - cy) ** 2) / (2 * 20**2))
        img = img * rng.rayleigh(0.8, img.shape)  # fully developed speckle is Rayleigh
        ep["images"].append(np.clip(img, 0, 255).astype(np.uint8))
        ep["orientation"].append(quat(p))
        ep["wrench"].append(np.r_[0.0, 0.0, 8.0 + rng.normal(0, 0.1), 0.0, 0.0, 0.0])
        ep["position"].append(np.r_[p, 0.1])
        ep["action"].append(a)
        ep["label"].append(int(np.linalg.norm(p) < 0.004))
        ep["time_ns"].append(i * 100_000_000)
        p = p + step
    out = {k: np.array(v) for k, v in ep.items()}
    out["joints"] = np.zeros((n, 6))
    out["phantom_seed"] = seed
    return out


def runner_scan(runner, ep: dict) -> list[np.ndarray]:
    """A policy runner's actions over the scan ``ep``, from reset (``us_train.rollout``)."""
    runner.reset()
    out = []
    for i in range(len(ep["images"])):
        obs = {k: ep[k][i] for k in ("orientation", "wrench", "position")}
        obs["image"] = ep["images"][i]
        out.append(np.asarray(runner.act(obs)))
    return out


def onnx_scan(sess, ep: dict, state: dict[str, np.ndarray]) -> tuple[np.ndarray, dict]:
    """An exported memory graph's actions over the scan ``ep`` (batch 1, uint8 images) from
    ``state`` (input name -> array), and its state after the scan."""
    names = list(state)
    out = []
    for i in range(len(ep["images"])):
        feeds = {
            "image": ep["images"][i][None, None],
            "orientation": ep["orientation"][i : i + 1].astype(np.float32),
            "wrench": ep["wrench"][i : i + 1].astype(np.float32),
            "position": ep["position"][i : i + 1].astype(np.float64),
            **state,
        }
        action, *nxt = sess.run(None, feeds)
        state = dict(zip(names, nxt, strict=True))
        out.append(action[0])
    return np.asarray(out), state


@pytest.fixture(scope="session")
def synthetic_dir(tmp_path_factory):
    """Directory of 10 synthetic .npz episodes (600 samples)."""
    d = tmp_path_factory.mktemp("synthetic")
    for s in range(10):
        save_episode_npz(d / f"ep{s:03d}.npz", synthetic_episode(s))
    return d


@pytest.fixture(scope="session")
def demo_log(tmp_path_factory):
    """A small MCAP log of sonographer demonstrations recorded by the real simulator."""
    import us_py

    d = tmp_path_factory.mktemp("demos")
    return us_py.record_demos(str(d / "demos.mcap"), NUM_DEMOS, SHORT_SCANS, 0)


#: Simulator config of the tests: 5 s scans (50 samples) keep recording cheap, and most of
#: a short scan is the approach, not the hold at the target, so actions carry information.
SHORT_SCANS = "[sim]\nmax_episode_s = 5.0\n"
#: Demonstrations of the pipeline tests (16 x 50 samples; 3 held out by the 8:2 split).
NUM_DEMOS = 16
