"""The kidney-in-view label: the simulator's ground truth at recorded poses, and a quality
network that learns it (``QualityConfig.target = "visible"``)."""

from __future__ import annotations

import numpy as np
import pytest

from us_train.data import load_episodes
from us_train.data.visibility import visible_fractions, with_visible_labels
from us_train.train import quality

#: Short scans that start 3-5 cm from the plane, where the kidney is often out of view.
FAR_SCANS = (
    "[sim]\nmax_episode_s = 5.0\n"
    "[start]\ndistance_min_m = 0.03\ndistance_max_m = 0.05\n"
    "[sonographer]\nsearch_probability = 1.0\nsurvey_leg_m = 0.03\n"
)


def _across(orientation: np.ndarray) -> np.ndarray:
    """The probe's +y axis in base of a [w,x,y,z] orientation."""
    w, x, y, z = orientation
    return np.array([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)])


def test_visible_fraction_at_a_pose_is_the_ground_truth_the_probe_would_have_there():
    import us_py

    env = us_py.Env()
    env.reset(3, 7)
    poses, truth = [], []
    for _ in range(6):
        obs, *_ = env.step(np.array([0.0, 0.004, 0.0, 1.0, 0.0, 0.0, 0.0]))
        poses.append(env.probe_pose())
        truth.append(env.ground_truth()["kidney_visible_fraction"])
    p = np.stack([a for a, _ in poses])
    o = np.stack([b for _, b in poses])
    # The probe has moved on since; each pose still gets the fraction it had there.
    np.testing.assert_allclose(env.visible_fraction_at(p, o), truth, atol=1e-12)
    # Across the standard plane the section shrinks to nothing within a few centimetres.
    sp, so = env.standard_plane()
    ys = np.linspace(-0.04, 0.04, 17)
    f = env.visible_fraction_at(sp + ys[:, None] * _across(so), np.tile(so, (17, 1)))
    assert f[8] > 0.8 and f[0] == 0.0 and f[-1] == 0.0
    assert np.all(np.diff(f[:9]) >= -1e-9) and np.all(np.diff(f[8:]) <= 1e-9)
    with pytest.raises(ValueError, match="orientation"):
        env.visible_fraction_at(p, o[:2])
    with pytest.raises(ValueError, match="pose 0"):
        env.visible_fraction_at(np.zeros((1, 3)), np.zeros((1, 4)))


@pytest.fixture(scope="module")
def far_log(tmp_path_factory):
    import us_py

    d = tmp_path_factory.mktemp("far")
    return us_py.record_demos(str(d / "far.mcap"), 10, FAR_SCANS, 3)


def test_visible_labels_are_the_thresholded_ground_truth(far_log):
    eps = load_episodes([far_log])
    fractions = visible_fractions(eps)
    labelled = with_visible_labels(eps, threshold=0.05)
    for ep, f, lab in zip(eps, fractions, labelled, strict=True):
        assert f.shape == (len(ep["images"]),)
        np.testing.assert_array_equal(lab["label"], (f >= 0.05).astype(np.uint8))
        assert lab["images"] is ep["images"]  # labels replaced, the data shared
    every = np.concatenate(fractions)
    # Far starts: both kinds of frame occur, and visible is not the acceptable label.
    assert 0.1 < (every >= 0.05).mean() < 0.95
    acceptable = np.concatenate([ep["label"] for ep in eps])
    assert (acceptable <= (every >= 0.05)).all()  # an acceptable plane shows the kidney
    assert (every >= 0.05).sum() > acceptable.sum()
    with pytest.raises(ValueError, match="phantom seed"):
        visible_fractions([{**eps[0], "phantom_seed": -1}])
    with pytest.raises(ValueError, match="threshold"):
        with_visible_labels(eps, threshold=0.0)


def test_a_quality_network_learns_whether_the_kidney_is_in_view_from_scratch(far_log, tmp_path):
    # No behaviour-cloning front (bc_checkpoint empty): a fresh network of the preset.
    res = quality.run(quality.QualityConfig(
        bc_checkpoint="", model="tiny", data=[far_log], out=str(tmp_path / "v"),
        epochs=5, batch_size=32, front_lr=1e-3, train_front=True, target="visible",
    ))  # fmt: skip
    assert res["target"] == "visible" and res["reference_accuracy"] is None
    # Kidney or speckle only: an easy picture to tell, learnt in a few epochs (the two
    # validation scans of 10 hold too few frames without a kidney to score on).
    assert res["train"]["balanced_accuracy"] > 0.9
    assert res["train"]["samples"] == 400
    with pytest.raises(ValueError, match="target"):
        quality.QualityConfig(target="kidney")
    with pytest.raises(ValueError, match="train_front"):
        quality.QualityConfig(bc_checkpoint="", train_front=False)
