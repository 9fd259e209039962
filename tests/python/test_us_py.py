"""The pyo3 bindings ``us_py`` against the real Rust simulator, robot model and log reader.

No mocks: every test drives the compiled module. Kinematics are checked against an
independent textbook Denavit-Hartenberg implementation of the UR5e (DESIGN.md values).
"""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import us_py  # noqa: E402  (the bindings are required: make py-bindings builds them)
from us_train.data.video import quaternion_deltas

ROOT = Path(__file__).resolve().parents[2]

# UR5e DH parameters (Universal Robots' published values; DESIGN.md "Known facts").
DH_D = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
DH_A = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
DH_ALPHA = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]

#: 3 s scans at the sample rate keep env tests cheap in a debug build.
SHORT = "[sim]\nmax_episode_s = 3.0\n"


def dh_fk(q) -> np.ndarray:
    """Flange (DH frame 6) in base from the standard DH convention."""
    t = np.eye(4)
    for i in range(6):
        ct, st = np.cos(q[i]), np.sin(q[i])
        ca, sa = np.cos(DH_ALPHA[i]), np.sin(DH_ALPHA[i])
        t = t @ np.array(
            [
                [ct, -st * ca, st * sa, DH_A[i] * ct],
                [st, ct * ca, -ct * sa, DH_A[i] * st],
                [0.0, sa, ca, DH_D[i]],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return t


def quat_to_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


# ---------------------------------------------------------------- module


def test_version_is_the_workspace_version():
    text = (ROOT / "Cargo.toml").read_text()
    version = re.search(r'\[workspace\.package\][^\[]*?version = "([^"]+)"', text, re.S)
    assert us_py.__version__ == version.group(1)


def test_the_held_out_boundary_is_the_simulators_one():
    """One training / held-out boundary (issue #18): the simulator's, read by every trainer."""
    from us_train import common
    from us_train.envs import kidney_scan
    from us_train.train import dagger, post_opt
    from us_train.train import eval as evaluate

    src = (ROOT / "crates" / "us_sim" / "src" / "phantom" / "mod.rs").read_text()
    boundary = int(re.search(r"pub const EVALUATION_SEED_START: u64 = (\d+);", src).group(1))
    assert us_py.EVALUATION_SEED_START == common.EVALUATION_SEED_START == boundary
    assert evaluate.HELD_OUT_START == kidney_scan.EVAL_SEED_START == boundary
    assert dagger.DaggerConfig().phantom_seed_max == boundary
    assert post_opt.PostOptConfig().phantom_seed_max == boundary


def test_every_public_callable_has_a_docstring():
    names = ["Robot", "Env", "VecEnv", "EnvSnapshot", "read_log", "record_demos"]
    for name in names:
        assert (getattr(us_py, name).__doc__ or "").strip(), name
    for cls in (us_py.Robot, us_py.Env, us_py.VecEnv):
        for attr in dir(cls):
            if not attr.startswith("_"):
                assert (getattr(cls, attr).__doc__ or "").strip(), f"{cls.__name__}.{attr}"


# ---------------------------------------------------------------- robot


def test_fk_of_zero_and_home_matches_closed_form():
    r = us_py.Robot()
    assert r.dof == 6 and r.root_frame == "base"
    # q = 0: arm stretched along base -x: (a2 + a3, -(d4 + d6), d1 - d5).
    p, o = r.fk(np.zeros(6), link="flange")
    np.testing.assert_allclose(p, [-0.8172, -0.2329, 0.0628], atol=1e-12)
    assert o[0] >= 0 and abs(np.linalg.norm(o) - 1) < 1e-12
    # UR home (0, -90, 0, -90, 0, 0) deg: arm straight up, z = d1 - a2 - a3 + d5.
    p, o = r.fk([0, -np.pi / 2, 0, -np.pi / 2, 0, 0], link="flange")
    np.testing.assert_allclose(p, [0.0, -0.2329, 1.0794], atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(o), [[-1, 0, 0], [0, 0, -1], [0, -1, 0]], atol=1e-12)


def test_fk_matches_textbook_dh_at_random_configurations():
    r = us_py.Robot()
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        p, o = r.fk(q, link="flange")
        t = dh_fk(q)
        np.testing.assert_allclose(p, t[:3, 3], atol=1e-12)
        np.testing.assert_allclose(quat_to_matrix(o), t[:3, :3], atol=1e-12)


def test_ik_round_trip_for_probe_and_flange():
    r = us_py.Robot()
    rng = np.random.default_rng(1)
    base_q = np.array([0.0, -1.3, 1.6, -1.87, -1.57, 0.0])
    for link in ("probe", "flange"):
        for _ in range(5):
            q = base_q + rng.uniform(-0.3, 0.3, 6)
            p, o = r.fk(q, link=link)
            q_ik = r.ik(p, o, seed=q + 0.05, link=link)
            assert q_ik.shape == (6,) and q_ik.dtype == np.float64
            p2, o2 = r.fk(q_ik, link=link)
            np.testing.assert_allclose(p2, p, atol=1e-9)
            assert abs(abs(np.dot(o2, o)) - 1) < 1e-12
    # Without a seed it still finds a solution of the same pose.
    p, o = r.fk(base_q)
    p2, _ = r.fk(r.ik(p, o))
    np.testing.assert_allclose(p2, p, atol=1e-9)


def test_jacobian_predicts_fk_motion():
    r = us_py.Robot()
    q = np.array([0.1, -1.2, 1.5, -1.9, -1.5, 0.2])
    j = r.jacobian(q, "probe")
    assert j.shape == (6, 6)
    dq = 1e-6 * np.arange(1, 7)
    # Central difference: its error is third order in dq (~1e-16 m here).
    p_plus, _ = r.fk(q + dq)
    p_minus, _ = r.fk(q - dq)
    np.testing.assert_allclose((p_plus - p_minus) / 2, j[:3] @ dq, atol=1e-13)
    assert r.manipulability(q) > 0
    assert r.manipulability(np.zeros(6)) < 1e-9  # stretched arm: wrist singularity


def test_robot_bad_inputs_raise_clear_errors():
    r = us_py.Robot()
    with pytest.raises(ValueError, match=r"q must have shape \(6,\), got shape \(5,\)"):
        r.fk(np.zeros(5))
    with pytest.raises(ValueError, match="unknown link `nope`.*probe"):
        r.fk(np.zeros(6), link="nope")
    with pytest.raises(ValueError, match="NaN"):
        r.fk([0, 0, np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match="unreachable"):
        r.ik([5.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="orientation"):
        r.ik([0.4, 0.0, 0.2], [0.0, 0.0, 0.0, 0.0])
    with pytest.raises(FileNotFoundError, match="missing.urdf"):
        us_py.Robot("/nonexistent/missing.urdf")


# ---------------------------------------------------------------- env


@pytest.fixture(scope="module")
def fast_env():
    """An env stepping at the sample rate (one render per step)."""
    env = us_py.Env(config_toml=SHORT)
    env.set_control_rate_hz(env.sample_rate_hz)
    return env


def test_reset_and_step_shapes_and_dtypes(fast_env):
    env = us_py.Env()
    assert (env.control_rate_hz, env.sample_rate_hz) == (2.0, 10.0)
    obs = env.reset(3, 7)
    assert obs["image"].shape == (224, 224) and obs["image"].dtype == np.uint8
    assert obs["image"].flags["C_CONTIGUOUS"]
    for key, n in (("orientation", 4), ("wrench", 6), ("position", 3)):
        assert obs[key].shape == (n,) and obs[key].dtype == np.float64, key
    assert obs["time_ns"] == 0
    assert obs["orientation"][0] >= 0 and abs(np.linalg.norm(obs["orientation"]) - 1) < 1e-9
    assert obs["image"].std() > 5, "a probe on the skin images tissue, not a blank screen"
    obs, info = env.step(np.zeros(7))
    assert obs["time_ns"] == 500_000_000  # one 2 Hz control period
    expected = {
        "acceptable": bool,
        "distance_m": float,
        "angle_rad": float,
        "centroid_offset_mm": float,
        "normal_force_n": float,
        "done": bool,
        "rejected_actions": int,
        "clamped_actions": int,
    }
    for key, typ in expected.items():
        assert isinstance(info[key], typ), key
    assert info["executed_action"].shape == (7,)
    # The force loop holds the probe on the skin near the 8 N setpoint.
    assert 2.0 < info["normal_force_n"] < 15.0
    truth = env.ground_truth()
    assert set(expected) - {"done", "rejected_actions", "clamped_actions"} <= set(truth)


def test_same_seeds_and_actions_give_identical_observations():
    a, b = us_py.Env(config_toml=SHORT), us_py.Env(config_toml=SHORT)
    oa, ob = a.reset(5, 11), b.reset(5, 11)
    np.testing.assert_array_equal(oa["image"], ob["image"])
    action = np.array([0.0005, -0.0003, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(2):
        oa, ia = a.step(action)
        ob, ib = b.step(action)
        np.testing.assert_array_equal(oa["image"], ob["image"])
        np.testing.assert_array_equal(oa["wrench"], ob["wrench"])
        assert ia["distance_m"] == ib["distance_m"]
    other = us_py.Env(config_toml=SHORT).reset(5, 12)
    assert not np.array_equal(other["image"], a.reset(5, 11)["image"])


def test_snapshot_restore_continues_bit_identically(fast_env):
    env = fast_env
    env.reset(2, 3)
    for _ in range(3):
        env.step(env.sonographer_action())
    snap = env.snapshot()
    actions = [env.sonographer_action() + 1e-4 * k for k in range(4)]
    first = [env.step(a) for a in actions]
    env.restore(snap)
    second = [env.step(a) for a in actions]
    for (o1, i1), (o2, i2) in zip(first, second, strict=True):
        np.testing.assert_array_equal(o1["image"], o2["image"])
        np.testing.assert_array_equal(o1["wrench"], o2["wrench"])  # sensor-noise RNG restored
        np.testing.assert_array_equal(o1["position"], o2["position"])
        assert o1["time_ns"] == o2["time_ns"] and i1["distance_m"] == i2["distance_m"]
    # A snapshot also moves to another env of the same config, even on another phantom.
    other = us_py.Env(config_toml=SHORT)
    other.reset(9, 9)
    other.restore(snap)
    o3, _ = other.step(actions[0])
    np.testing.assert_array_equal(o3["image"], first[0][0]["image"])


def test_following_the_sonographer_reduces_the_distance(fast_env):
    env = fast_env
    env.reset(4, 21)
    start = env.ground_truth()
    for _ in range(25):
        a = env.sonographer_action()
        assert a.shape == (7,) and a.dtype == np.float64
        # A hand moves ~1 mm per 0.1 s sample at most (8 mm/s).
        assert np.linalg.norm(a[:3]) <= 0.0009
        _, info = env.step(a)
    assert info["distance_m"] < start["distance_m"] - 0.01
    assert info["angle_rad"] < start["angle_rad"]
    # Going the other way makes it worse.
    env.reset(4, 21)
    for _ in range(10):
        _, away = env.step(-env.sonographer_action())
    assert away["distance_m"] > start["distance_m"]


def test_nan_action_is_rejected_and_observations_stay_finite(fast_env):
    env = fast_env
    env.reset(1, 1)
    before = env.probe_pose()[0]
    obs, info = env.step(np.full(7, np.nan))
    assert info["rejected_actions"] == 1 and info["status"] == "rejected_non_finite"
    for key in ("orientation", "wrench", "position"):
        assert np.all(np.isfinite(obs[key])), key
    np.testing.assert_allclose(obs["position"][:2], before[:2], atol=1e-4)
    _, info = env.step([0.0, 0.0, 0.0, 0.0, np.inf, 0.0, 0.0])
    assert info["rejected_actions"] == 2


def test_vec_env_matches_single_envs():
    vec = us_py.VecEnv(2, config_toml=SHORT)
    vec.set_control_rate_hz(10.0)
    obs = vec.reset([3, 4], [5, 6])
    assert obs["image"].shape == (2, 224, 224) and obs["image"].dtype == np.uint8
    assert obs["orientation"].shape == (2, 4) and obs["time_ns"].dtype == np.int64
    single = us_py.Env(config_toml=SHORT)
    single.set_control_rate_hz(10.0)
    so = single.reset(4, 6)
    np.testing.assert_array_equal(obs["image"][1], so["image"])
    for _ in range(3):
        acts = vec.sonographer_actions()
        assert acts.shape == (2, 7)
        np.testing.assert_array_equal(acts[1], single.sonographer_action())
        obs, info = vec.step(acts)
        so, si = single.step(acts[1])
        np.testing.assert_array_equal(obs["image"][1], so["image"])
        np.testing.assert_array_equal(obs["wrench"][1], so["wrench"])
        assert info["distance_m"][1] == si["distance_m"]
    assert info["executed_action"].shape == (2, 7) and info["done"].dtype == np.bool_
    assert info["acceptable"].shape == (2,)


def test_vec_env_releases_the_gil_while_stepping():
    vec = us_py.VecEnv(2)
    # 0.2 Hz: each step is 2,500 servo ticks per env, long enough (tens of ms even on a
    # fast machine) for a 1 ms counter to tick many times if, and only if, the GIL is free.
    vec.set_control_rate_hz(0.2)
    vec.reset([0, 1], [0, 1])
    stamps = []
    running = threading.Event()
    stop = threading.Event()

    def count():
        running.set()
        while not stop.is_set():
            stamps.append(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    running.wait()
    t0 = time.perf_counter()
    vec.step(np.zeros((2, 7)))
    t1 = time.perf_counter()
    stop.set()
    t.join()
    # With the GIL held the counter could not run at all inside [t0, t1].
    inside = sum(t0 < s < t1 for s in stamps)
    assert t1 - t0 > 0.02, f"the step took {t1 - t0:.4f} s, too short to tell"
    assert inside >= 3, (inside, t1 - t0)


def test_env_bad_inputs_raise_clear_errors():
    env = us_py.Env(config_toml=SHORT)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(7))
    with pytest.raises(
        ValueError, match=r"phantom_seed must be an integer in \[0, 2\^64\), got -1"
    ):
        env.reset(-1, 0)
    with pytest.raises(TypeError, match="start_seed"):
        env.reset(0, 1.5)
    env.reset(0, 0)
    with pytest.raises(ValueError, match=r"action must have shape \(7,\), got shape \(3,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="action must be a float array"):
        env.step(["a"] * 7)
    with pytest.raises(ValueError, match=r"sim\.control_rate_hz"):
        env.set_control_rate_hz(-1.0)
    with pytest.raises(ValueError, match="force_limt_n"):
        us_py.Env(config_toml="[controller]\nforce_limt_n = 1.0\n")
    with pytest.raises(ValueError, match=r"controller\.force_limit_n.*500"):
        us_py.Env(config_toml="[controller]\nforce_limit_n = 500.0\n")
    with pytest.raises(FileNotFoundError, match="nope.toml"):
        us_py.Env(config_path="/nonexistent/nope.toml")
    with pytest.raises(ValueError, match="not both"):
        us_py.Env(config_toml="", config_path="x.toml")
    vec = us_py.VecEnv(2, config_toml=SHORT)
    with pytest.raises(ValueError, match="phantom_seeds must have 2 entries"):
        vec.reset([1], [1, 2])
    vec.reset([1, 2], [1, 2])
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 7\), got shape \(2, 6\)"):
        vec.step(np.zeros((2, 6)))
    with pytest.raises(ValueError, match="num_envs"):
        us_py.VecEnv(0)


def test_shipped_config_file_loads():
    env = us_py.Env(config_path=str(ROOT / "configs" / "sim.toml"))
    assert env.control_rate_hz == 2.0 and "[sim]" in env.config_toml


# ---------------------------------------------------------------- logs


def test_record_demos_then_read_log_round_trip(tmp_path):
    path = us_py.record_demos(str(tmp_path / "demos.mcap"), 2, SHORT, seed=3)
    assert Path(path).is_file()
    eps = us_py.read_log(path)
    assert [e["index"] for e in eps] == [0, 1]
    assert [e["phantom_seed"] for e in eps] == [0, 1]  # phantom.seed + k
    last_t = -1
    for e in eps:
        n = e["num_samples"]
        assert 10 <= n <= 30  # at most 3 s at 10 Hz; ended early only when held at the target
        assert e["outcome"] in ("reached", "timeout")
        assert e["images"].shape == (n, 224, 224) and e["images"].dtype == np.uint8
        assert e["images"].flags["C_CONTIGUOUS"]
        for key, k in (("orientation", 4), ("wrench", 6), ("position", 3), ("action", 7)):
            assert e[key].shape == (n, k) and e[key].dtype == np.float64, key
            assert np.all(np.isfinite(e[key])), key
        assert e["joints"].shape == (n, 6) and np.all(np.isfinite(e["joints"]))
        assert e["label"].dtype == np.uint8 and set(np.unique(e["label"])) <= {0, 1}
        assert e["time_ns"].dtype == np.int64
        dt = np.diff(e["time_ns"])
        assert np.all(dt == 100_000_000) and e["time_ns"][0] > last_t  # 10 Hz, monotonic
        last_t = e["time_ns"][-1]
        # The logged action is the executed motion to the next sample.
        np.testing.assert_allclose(e["action"][:-1, :3], np.diff(e["position"], axis=0), atol=0)
        np.testing.assert_allclose(
            e["action"][:-1, 3:], quaternion_deltas(e["orientation"]), atol=1e-15
        )
        assert np.all(np.linalg.norm(e["action"][:, :3], axis=1) < 0.002)
        # The sonographer approaches the standard plane.
        assert e["distance_m"][-1] < e["distance_m"][0]
        # The robot model puts the probe where the log says it was.
        p, _ = us_py.Robot().fk(e["joints"][n // 2])
        np.testing.assert_allclose(p, e["position"][n // 2], atol=1e-9)
    # Same arguments, same file content.
    again = us_py.read_log(us_py.record_demos(str(tmp_path / "again.mcap"), 2, SHORT, seed=3))
    np.testing.assert_array_equal(again[1]["images"], eps[1]["images"])
    np.testing.assert_array_equal(again[1]["action"], eps[1]["action"])


def test_read_log_gives_synthetic_values_exactly(tmp_path):
    path = us_py.write_synthetic_log(str(tmp_path / "syn.mcap"), episodes=2, samples=6)
    eps = us_py.read_log(path)
    assert len(eps) == 2 and all(e["num_samples"] == 6 for e in eps)
    r, c = np.mgrid[0:224, 0:224].astype(np.int64)
    for e_idx, ep in enumerate(eps):
        for i in (0, 5):
            v = 7 * r + 13 * c + 31 * i + 101 * e_idx + ((2654435761 * r * c + 40503 * i) >> 7)
            np.testing.assert_array_equal(ep["images"][i], (v % 256).astype(np.uint8))
        np.testing.assert_array_equal(ep["label"], [1, 0, 0, 1, 0, 0])  # i % 3 == 0
        assert ep["phantom_seed"] == 100 + e_idx


def test_read_log_bad_inputs(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.mcap"):
        us_py.read_log(str(tmp_path / "missing.mcap"))
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file" * 10)
    with pytest.raises(RuntimeError):
        us_py.read_log(str(junk))
    with pytest.raises(ValueError, match="compression"):
        us_py.write_synthetic_log(str(tmp_path / "x.mcap"), compression="gzip")
    with pytest.raises(ValueError, match="num_demos"):
        us_py.record_demos(str(tmp_path / "x.mcap"), 0, SHORT)
    with pytest.raises(ValueError, match="seed must be an integer"):
        us_py.record_demos(str(tmp_path / "x.mcap"), 1, SHORT, seed=-3)
    with pytest.raises(FileNotFoundError, match="output directory"):
        us_py.record_demos(str(tmp_path / "no" / "x.mcap"), 1, SHORT)
