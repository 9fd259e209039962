"""The Rust closed loop (``us-runtime``: iceoryx2 nodes, tract) on a list of scans, read back
as the evaluation's episodes, and its agreement with the Python evaluation of the same policy.

Two agreements: ``agreement`` compares the two closed loops, each on its own trajectory (the
same outcome; their actions part once float arithmetic has moved the probe by ~1e-10 m and
the 8-bit image or the contact amplified it). ``replay`` drives Python's env with the Rust
loop's own commands: the env reaches the Rust loop's states bit for bit, so torch's action at
each of them compares with the one tract computed there, over whole scans.

``run`` writes a session config (the evaluation's sim config, the exported networks, the scans,
``lockstep = true`` so the run does not depend on the machine's speed, and
``stop_when_converged = false`` so every scan runs to the sim's episode limit as Python's
do), runs ``us-runtime --config ... --summary ...`` and returns its summary JSON. The per-scan
metrics in it come from ``us_sim::metrics``, the code ``us_train.train.eval`` calls through
``us_py.scan_metrics``: one definition, two loops.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import torch

import us_py
from us_train import common
from us_train.rollout import Ensemble, load_policy, make_runner

#: A scan: ``(phantom seed, start seed)``, or a ``policy.scans`` table with an explicit
#: ``start_position`` (m, in ``base``) and ``start_orientation`` (``[w, x, y, z]``).
Scan = tuple[int, int] | dict[str, Any]

#: Keys of a Rust scan summary copied into the evaluation's episode form as they are.
SCAN_KEYS = (
    "success", "overshoot", "steps_to_target", "first_acceptable_step",
    "final_centroid_offset_mm", "failure", "start_direction", "start_side", "start_distance_m",
    "start_target_in_probe_m", "q_trace", "force_trace", "distance_trace", "visible_trace",
    "contact_trace", "judgement", "tracking_rms_m",
)  # fmt: skip


def scan_entry(scan: Scan) -> dict[str, Any]:
    """One ``policy.scans`` table of the runtime's config."""
    if isinstance(scan, dict):
        return dict(scan)
    phantom, start = scan
    return {"phantom_seed": int(phantom), "start_seed": int(start)}


def session_config(
    sim_toml: str, models: str | Path, scans: list[Scan], summary: str | Path,
    logs: str | Path, quality: bool = True, lockstep: bool = True,
) -> str:  # fmt: skip
    """The runtime's config: ``sim_toml`` with the ``[policy]`` and ``[logging]`` of the run
    (``lockstep`` False: real time, late actions replaced by holds, as deployed)."""
    data = common.tomllib.loads(sim_toml) if sim_toml else {}
    models = Path(models)
    data["policy"] = {
        "kind": "onnx",
        "policy_onnx": str(models / "policy.onnx"),
        "quality_onnx": str(models / "quality.onnx") if quality else "",
        "lockstep": lockstep,
        "stop_when_converged": False,
        "scans": [scan_entry(s) for s in scans],
        "summary_json": str(summary),
    }
    data["logging"] = {**data.get("logging", {}), "dir": str(logs)}
    return common.to_toml(data)


def run(
    us_runtime: str | Path, sim_toml: str, models: str | Path, scans: list[Scan],
    out: str | Path, quality: bool = True, lockstep: bool = True,
) -> dict[str, Any]:  # fmt: skip
    """Runs the Rust loop on ``scans``; its summary JSON (also written to ``out``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = out / "summary.json"
    summary.unlink(missing_ok=True)
    cfg = out / "session.toml"
    cfg.write_text(
        session_config(sim_toml, models, scans, summary, out / "logs", quality, lockstep)
    )
    p = subprocess.run(
        [str(us_runtime), "--config", str(cfg)], capture_output=True, text=True, check=False
    )
    (out / "session.log").write_text(p.stdout + p.stderr)
    if p.returncode != 0 or not summary.exists():
        raise RuntimeError(
            f"us-runtime --config {cfg} exited {p.returncode}: {p.stderr.strip()[-600:]}"
        )
    return json.loads(summary.read_text())


def episodes(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """The Rust summary's scans in the evaluation's episode form (``eval.summarize`` and
    ``eval.compare`` take them), with ``action_trace`` the commanded action per step."""
    out = []
    for e in summary["sim"]["episodes"]:
        s = e["scan"]
        ep = {k: s[k] for k in SCAN_KEYS}
        ep.update(
            phantom_seed=e["phantom_seed"],
            start_seed=e["start_seed"],
            start_position=e["start_position"],
            start_orientation=e["start_orientation"],
            final_distance_m=e["final_distance_m"],
            final_angle_rad=e["final_angle_rad"],
            peak_force_n=e["peak_force_n"],
            steps=e["steps"],
            action_trace=s["actions"],
            command_kinds=s["command_kinds"],
        )
        if not ep["q_trace"]:
            ep["q_trace"] = [float("nan")]
        out.append(ep)
    return out


def agreement(
    python: list[dict[str, Any]], rust: list[dict[str, Any]], action_std: list[float]
) -> dict[str, Any]:
    """How closely the two loops agree on the same scans: the largest per-step action
    difference in normalised units (divided by the policy's action std), per scan and over
    all, and whether each scan's outcome (success, failure mode) is the same."""
    std = np.asarray(action_std, np.float64)
    keys = [(e["phantom_seed"], e["start_seed"]) for e in python]
    if keys != [(e["phantom_seed"], e["start_seed"]) for e in rust]:
        raise ValueError("agreement: the two loops did not run the same scans in the same order")
    per_scan = []
    for p, r in zip(python, rust, strict=True):
        a, b = np.asarray(p["action_trace"], np.float64), np.asarray(r["action_trace"], np.float64)
        n = min(len(a), len(b))
        diff = float(np.abs((a[:n] - b[:n]) / std).max()) if n else 0.0
        per_scan.append(
            {
                "phantom_seed": p["phantom_seed"],
                "start_seed": p["start_seed"],
                "steps": [len(a), len(b)],
                "max_action_diff_normalised": diff,
                "same_success": bool(p["success"]) == bool(r["success"]),
                "same_failure": p.get("failure") == r.get("failure"),
                "final_distance_diff_m": abs(p["final_distance_m"] - r["final_distance_m"]),
            }
        )
    return {
        "scans": len(per_scan),
        "max_action_diff_normalised": max(
            (s["max_action_diff_normalised"] for s in per_scan), default=0.0
        ),
        "same_success": sum(s["same_success"] for s in per_scan),
        "same_failure": sum(s["same_failure"] for s in per_scan),
        "same_steps": sum(s["steps"][0] == s["steps"][1] for s in per_scan),
        "per_scan": per_scan,
    }


def against_python(
    sim_toml: str,
    policy_checkpoint: str | Path,
    scans: list[Scan],
    python: list[dict[str, Any]],
    summary: dict[str, Any],
) -> dict[str, Any]:
    """The Rust loop's run of a policy (``run``'s ``summary``) against the Python evaluation's
    ``episodes`` of the same scans: each loop's summary, the paired comparison, both agreements
    (``agreement``, ``replay``) and the Rust loop's latency."""
    from us_train.train import eval as evaluate

    rust = episodes(summary)
    std = action_std(load_policy(str(policy_checkpoint)))
    return {
        "python": evaluate.summarize(python),
        "rust": evaluate.summarize(rust),
        "pair": evaluate.compare(python, rust),
        "agreement": agreement(python, rust, std),
        "replay": replay(sim_toml, policy_checkpoint, scans, rust),
        "loop_latency": summary["sim"]["loop_latency"],
    }


def action_std(policy: Any) -> list[float]:
    """The action std a policy (``load_policy``'s: one, or an ``Ensemble``) normalises by: an
    ensemble's first member's."""
    return (policy.members[0] if isinstance(policy, Ensemble) else policy).stats().action_std


@torch.no_grad()
def replay(
    sim_toml: str, policy_checkpoint: str | Path, scans: list[Scan], rust: list[dict[str, Any]]
) -> dict[str, Any]:
    """Teacher-forced parity on the Rust loop's ``scans`` (``rust``: the ``episodes`` of its
    summary): one Python env per scan, reset as the Rust loop reset it (the start seed, or
    the explicit pose) and stepped with the Rust loop's commanded actions, and the torch
    policy (``PolicyRunner``, its memory included) acting on every observation on the way.
    Returns the largest difference of torch's action from tract's, normalised by the
    policy's action std (an ensemble's: its first member's), per scan and over all, and how far
    the replayed states are from the Rust loop's own (the distance to the plane, m: 0 when the
    replay is exact)."""
    policy = load_policy(str(policy_checkpoint))
    std = np.asarray(action_std(policy), np.float64)
    per_scan = []
    if len(scans) != len(rust):
        raise ValueError(f"replay: {len(scans)} scans but {len(rust)} Rust episodes")
    for scan, ep in zip(scans, rust, strict=True):
        spec = scan_entry(scan)
        env = us_py.Env(config_toml=sim_toml)
        pose = None
        if "start_position" in spec:
            pose = (np.asarray(spec["start_position"]), np.asarray(spec["start_orientation"]))
        obs = env.reset(spec["phantom_seed"], spec.get("start_seed", 0), start_pose=pose)
        runner = make_runner(policy)
        diffs, state_error = [], 0.0
        for t, commanded in enumerate(ep["action_trace"]):
            a = runner.act(obs)
            diffs.append(float(np.abs((a - np.asarray(commanded)) / std).max()))
            obs, _ = env.step(np.asarray(commanded, np.float64))
            distance = env.ground_truth()["distance_m"]
            state_error = max(state_error, abs(distance - ep["distance_trace"][t]))
        per_scan.append(
            {
                "phantom_seed": ep["phantom_seed"],
                "start_seed": ep["start_seed"],
                "steps": len(diffs),
                "max_action_diff_normalised": max(diffs, default=0.0),
                "max_state_diff_m": state_error,
            }
        )
    return {
        "scans": len(per_scan),
        "steps": sum(s["steps"] for s in per_scan),
        "max_action_diff_normalised": max(
            (s["max_action_diff_normalised"] for s in per_scan), default=0.0
        ),
        "max_state_diff_m": max((s["max_state_diff_m"] for s in per_scan), default=0.0),
        "per_scan": per_scan,
    }
