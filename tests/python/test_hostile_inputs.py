"""Hostile inputs through the Python bindings (issue #14): a URDF nested deep enough to
overflow the parser's stack, duplicate names, a wrong root, an out-of-range control rate
and a snapshot restored into an env of another config are ValueErrors, never a crash."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

import us_py

SHORT = "[sim]\nmax_episode_s = 3.0\n"


def test_a_deeply_nested_urdf_is_a_value_error_not_a_segfault(tmp_path):
    path = tmp_path / "deep.urdf"
    depth = 100_000  # the tester's 700 kB file
    path.write_text(
        '<robot name="deep"><link name="a"><visual>'
        + "<x>" * depth
        + "</x>" * depth
        + "</visual></link></robot>"
    )
    # In a child process: the old loader killed the interpreter with SIGSEGV.
    code = textwrap.dedent(
        f"""
        import us_py
        try:
            us_py.Robot({str(path)!r})
        except ValueError as e:
            print("ValueError:", e)
        """
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, f"child died with {run.returncode}: {run.stderr[-2000:]}"
    assert "ValueError:" in run.stdout, run.stdout
    assert str(path) in run.stdout and "256" in run.stdout, run.stdout


def test_duplicate_joint_names_and_a_wrong_root_are_value_errors(tmp_path):
    dup = tmp_path / "dup.urdf"
    dup.write_text(
        '<robot name="d"><link name="a"/><link name="b"/><link name="c"/>'
        '<joint name="j" type="continuous"><parent link="a"/><child link="b"/></joint>'
        '<joint name="j" type="continuous"><parent link="b"/><child link="c"/></joint>'
        "</robot>"
    )
    with pytest.raises(ValueError, match="joint `j` is defined twice"):
        us_py.Robot(str(dup))
    sdf = tmp_path / "model.sdf"
    sdf.write_text('<sdf version="1.6"><link name="a"/></sdf>')
    with pytest.raises(ValueError, match=r"<sdf>.*expected one <robot> element"):
        us_py.Robot(str(sdf))


@pytest.mark.parametrize("hz", [1e-4, 0.05, 5000.0, float("nan"), -1.0])
def test_a_control_rate_outside_the_config_range_is_a_value_error(hz):
    env = us_py.Env(config_toml=SHORT)
    with pytest.raises(ValueError, match=r"sim\.control_rate_hz.*\[0\.1, 1000\]"):
        env.set_control_rate_hz(hz)
    assert env.control_rate_hz == 2.0, "a rejected rate changes nothing"
    vec = us_py.VecEnv(2, config_toml=SHORT)
    with pytest.raises(ValueError, match=r"sim\.control_rate_hz"):
        vec.set_control_rate_hz(hz)


def test_a_snapshot_of_another_config_is_a_value_error():
    a = us_py.Env(config_toml=SHORT)
    b = us_py.Env(config_toml=SHORT + "[contact]\nstiffness_n_per_m = 900.0\n")
    a.set_render_images(False)
    a.reset(2, 3)
    snap = a.snapshot()
    with pytest.raises(ValueError, match=r"another config.*\[contact\]"):
        b.restore(snap)
    same = us_py.Env(config_toml=SHORT)
    same.restore(snap)  # the same config still restores
