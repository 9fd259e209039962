"""Export of the policy and the state-quality network to ONNX, checked with onnxruntime.

Legacy TorchScript exporter (``dynamo=False``), opset 17, model in eval mode; tract (used by
the Rust runtime, crates/us_infer) runs Conv/BatchNorm/Relu/Gemm/Concat/AveragePool from it.
Each graph takes raw inputs and gives raw outputs (normalisation is inside the graph):

    image        (N, 1, 224, 224)  float32 pixel values 0..255 (or uint8 with image_dtype)
    orientation  (N, 4)            float32 [w, x, y, z], probe in base
    wrench       (N, 6)            float32 [fx, fy, fz, tx, ty, tz] in ft_sensor, N and N m
    -> action    (N, 7)            float32 [dpx, dpy, dpz, dow, dox, doy, doz] per sample
    -> quality   (N, 1)            float32 q(s) in [0, 1]

A policy with memory (``history_lag`` = k > 0) carries its memory explicitly: after the three
inputs come the probe position and the ``MemoryState`` tensors, and after the action the next
state, which the runtime feeds back at the next step (zeros after reset; see
``modeling_deng.memory_step``):

    position             (N, 3)            float64 probe position in base, m
    memory_images        (N, k, 224, 224)  the image input's dtype: the last k frames
    memory_positions     (N, k, 3)         float64
    memory_orientations  (N, k, 4)         float32
    memory_steps         (N, 1)            float32 steps since reset
    -> memory_*_next                       the same four, one step on

The sidecar's ``state`` lists each (input, output) pair with its shape and dtype.

An ensemble directory (``us_train.rollout.ENSEMBLE_FILE``) as the policy checkpoint exports as
one graph with the members' mean action and every member's state, prefixed ``m0_``, ``m1_``, ...
(``us_train.train.export_ensemble``).

Beside ``policy.onnx`` and ``quality.onnx`` go ``policy.json`` and ``quality.json`` with the
input/output names, shapes and dtypes, the normalisation statistics, the model config, the
SHA-256 of the weights and of the ONNX file, and the measured torch-vs-onnxruntime difference.
"""

from __future__ import annotations

import argparse
import hashlib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from us_train import common
from us_train.policies.deng import DengPolicy
from us_train.policies.deng.modeling_deng import (
    MemoryExport,
    MemoryState,
    PolicyExport,
    QualityExport,
    memory_step,
)

INPUT_NAMES = ["image", "orientation", "wrench"]
#: Suffix of a state output's name: input ``memory_images`` -> output ``memory_images_next``.
NEXT = "_next"


@dataclass
class ExportConfig:
    """What to export and where."""

    #: Checkpoint of the policy (BC or post-optimized).
    policy_checkpoint: str = "runs/post_opt/final"
    #: Checkpoint whose quality head is exported (default: the policy checkpoint).
    quality_checkpoint: str = ""
    out: str = "models"
    opset: int = 17
    #: float32 (pixel values 0..255) or uint8 image input.
    image_dtype: str = "float32"
    #: Samples of the onnxruntime parity check.
    check_samples: int = 8
    #: Largest allowed |torch - onnxruntime| (raw output units); larger fails the export.
    tolerance: float = 1e-4
    seed: int = 0

    def __post_init__(self) -> None:
        if self.image_dtype not in ("float32", "uint8"):
            raise ValueError(
                f"ExportConfig.image_dtype = {self.image_dtype!r}: expected 'float32' or 'uint8'"
            )
        if not 7 <= self.opset <= 18:
            raise ValueError(f"ExportConfig.opset = {self.opset}: expected 7..18 (tract, legacy)")


def sample_inputs(
    model: DengPolicy, n: int, seed: int, image_dtype: str = "float32"
) -> dict[str, np.ndarray]:
    """Plausible raw inputs: random frames, unit quaternions (w >= 0), wrenches near the stats
    (and probe positions, for a policy with memory)."""
    rng = np.random.default_rng(seed)
    size = model.config.image_size
    img = rng.integers(0, 256, (n, 1, size, size)).astype(np.uint8)
    st = model.stats()
    q = np.asarray(st.orientation_mean) + rng.normal(0, 1, (n, 4)) * np.asarray(st.orientation_std)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    w = np.asarray(st.wrench_mean) + rng.normal(0, 1, (n, 6)) * np.asarray(st.wrench_std)
    feeds = {
        "image": img if image_dtype == "uint8" else img.astype(np.float32),
        "orientation": q.astype(np.float32),
        "wrench": w.astype(np.float32),
    }
    if model.uses_history:  # the memory's motion input reads the probe position
        # Around the UR5e's reach, mm-scale differences between samples (as between steps).
        feeds["position"] = np.array([0.45, -0.1, 0.25]) + rng.normal(0, 2e-3, (n, 3))
    return feeds


def memory_state(model: DengPolicy, n: int, image_dtype: str) -> MemoryState:
    """The reset state of a policy with memory, in the exported graph's dtypes."""
    dt = torch.uint8 if image_dtype == "uint8" else torch.float32
    return MemoryState.for_model(model, n, dt)


def state_names(model: DengPolicy) -> tuple[str, ...]:
    """The names of the state tensors a policy with memory carries, in graph order."""
    return MemoryState.names_for(model.config)


def policy_input_names(model: DengPolicy) -> list[str]:
    """The policy graph's inputs, in order."""
    return [*INPUT_NAMES, "position", *state_names(model)] if model.uses_history else INPUT_NAMES


def policy_output_names(model: DengPolicy) -> list[str]:
    """The policy graph's outputs, in order."""
    if not model.uses_history:
        return ["action"]
    return ["action", *(n + NEXT for n in state_names(model))]


def export_model(
    model: DengPolicy, kind: str, path: str | Path, opset: int = 17, image_dtype: str = "float32"
) -> Path:
    """Writes ``kind`` (``policy`` or ``quality``) of ``model`` as an ONNX file."""
    if kind not in ("policy", "quality"):
        raise ValueError(f"export kind {kind!r}: expected 'policy' or 'quality'")
    if kind == "policy" and model.config.oracle:
        raise ValueError(
            "export: this policy has oracle = true (it reads the simulator's ground truth, a "
            "diagnostic no robot has); export a policy without the oracle input"
        )
    model = model.cpu().eval()
    ex = sample_inputs(model, 2, 0, image_dtype)
    args = tuple(torch.from_numpy(ex[k]) for k in INPUT_NAMES)
    if kind == "quality":
        wrapper: torch.nn.Module = QualityExport(model)
        inputs, outputs = INPUT_NAMES, ["quality"]
    elif model.uses_history:
        wrapper = MemoryExport(model)
        args = (
            *args,
            torch.from_numpy(ex["position"]),
            *memory_state(model, 2, image_dtype).tensors(),
        )
        inputs, outputs = policy_input_names(model), policy_output_names(model)
    else:
        wrapper = PolicyExport(model)
        inputs, outputs = INPUT_NAMES, ["action"]
    return write_onnx(wrapper, args, path, inputs, outputs, opset)


def write_onnx(
    wrapper: torch.nn.Module, args: tuple, path: str | Path, inputs: list[str],
    outputs: list[str], opset: int,
) -> Path:  # fmt: skip
    """Writes ``wrapper`` (in eval mode) traced on ``args`` as a checked ONNX file, every input
    and output with a dynamic batch axis."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # the legacy exporter is on purpose
        torch.onnx.export(
            wrapper.eval(),
            args,
            str(path),
            dynamo=False,
            opset_version=opset,
            input_names=inputs,
            output_names=outputs,
            dynamic_axes={name: {0: "N"} for name in [*inputs, *outputs]},
            do_constant_folding=True,
        )
    import onnx

    onnx.checker.check_model(onnx.load(str(path)))
    return path


def moved_feeds(feeds: dict[str, np.ndarray], t: int) -> dict[str, np.ndarray]:
    """The inputs and probe position of step ``t`` of the memory parity check: sample t mod N
    of ``feeds`` in row 0, the probe moved by t mm (so the motion input is not zero)."""
    roll = {k: np.roll(v, t, axis=0) for k, v in feeds.items()}
    roll["position"] = roll["position"] + 1e-3 * t * np.array([0.3, 1.0, 0.0])
    return {k: roll[k] for k in (*INPUT_NAMES, "position")}


def memory_rollout(
    model: DengPolicy, feeds: dict[str, np.ndarray], steps: int, image_dtype: str
) -> list[dict[str, np.ndarray]]:
    """Per step, the graph's feeds and torch's outputs for a policy with memory driven through
    ``steps`` steps from reset: step t sees sample t mod N of ``feeds`` moved by t mm (so the
    motion input is not zero), all N samples as one batch."""
    n = len(feeds["image"])
    state = memory_state(model, n, image_dtype)
    out = []
    for t in range(steps):
        step_feeds = moved_feeds(feeds, t)
        step_feeds.update(
            {name: t.numpy() for name, t in zip(state_names(model), state.tensors(), strict=True)}
        )
        with torch.no_grad():
            args = [torch.from_numpy(step_feeds[k]) for k in (*INPUT_NAMES, "position")]
            r = memory_step(model, *args, state)
        state = r.state
        outputs = {"action": r.action.numpy()}
        outputs.update(
            {n + NEXT: t.numpy() for n, t in zip(state_names(model), state.tensors(), strict=True)}
        )
        out.append({"feeds": step_feeds, "outputs": outputs})
    return out


#: Steps of the memory parity check: past the lag, so the memory is full and rolling.
MEMORY_CHECK_STEPS = 6


def onnx_parity(
    model: DengPolicy, kind: str, path: str | Path, n: int, seed: int, image_dtype: str
) -> float:
    """Largest |torch - onnxruntime| over ``n`` sample inputs (over ``MEMORY_CHECK_STEPS``
    steps from reset, every output of the state included, for a policy with memory)."""
    import onnxruntime as ort

    model = model.cpu().eval()
    feeds = sample_inputs(model, n, seed, image_dtype)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    if kind == "policy" and model.uses_history:
        worst = 0.0
        state = None
        names = policy_output_names(model)
        for step in memory_rollout(model, feeds, MEMORY_CHECK_STEPS, image_dtype):
            f = dict(step["feeds"])
            if state is not None:  # onnxruntime runs on its own state, not torch's
                f.update(state)
            got = sess.run(None, f)
            state = {a: g for a, g in zip(state_names(model), got[1:], strict=True)}
            for name, g in zip(names, got, strict=True):
                want = step["outputs"][name]
                if g.shape != want.shape:
                    raise AssertionError(f"{path}: {name} {g.shape} from onnxruntime, {want.shape}")
                worst = max(worst, float(np.abs(g.astype(np.float64) - want).max()))
        return worst
    got = sess.run(None, {k: feeds[k] for k in INPUT_NAMES})[0]
    with torch.no_grad():
        t = [torch.from_numpy(feeds[k]) for k in INPUT_NAMES]
        want = (model.action(*t) if kind == "policy" else model.quality(*t)).numpy()
    if got.shape != want.shape:
        raise AssertionError(f"{path}: onnxruntime output {got.shape}, torch {want.shape}")
    return float(np.abs(got - want).max())


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def state_specs(model: DengPolicy, image_dtype: str) -> list[dict[str, Any]]:
    """The sidecar's ``state`` of a policy with memory: each state tensor's input and output
    names, shape, dtype and meaning, in graph order."""
    size = model.config.image_size
    k = model.config.history_lag
    specs = [
        (["N", k, size, size], image_dtype, f"the last {k} image inputs, oldest first"),
        (["N", k, 3], "float64", f"the last {k} probe positions in base, m"),
        (["N", k, 4], "float32", f"the last {k} orientations [w, x, y, z]"),
        (
            ["N", 1],
            "float32",
            "control steps since reset (0: reset, the next step fills the memory)",
        ),
    ]
    if model.config.carries_start:
        specs += [
            (["N", 3], "float64", "the scan's first probe position in base, m"),
            (["N", 4], "float32", "the scan's first orientation [w, x, y, z]"),
        ]
    if model.config.history_best_view:
        specs += [
            (["N", 1], "float32", "the best view score since reset (clamped quality logit)"),
            (["N", 3], "float64", "the probe position in base where it was seen, m"),
        ]
    return [
        {"input": n, "output": n + NEXT, "shape": shape, "dtype": dtype, "meaning": meaning}
        for n, (shape, dtype, meaning) in zip(state_names(model), specs, strict=True)
    ]


def sidecar(
    model: DengPolicy, kind: str, onnx_path: Path, cfg: ExportConfig, diff: float, ckpt: str
) -> dict[str, Any]:
    """The JSON description of one exported graph."""
    size = model.config.image_size
    out_name, out_shape = ("action", ["N", 7]) if kind == "policy" else ("quality", ["N", 1])
    memory = kind == "policy" and model.uses_history
    state = state_specs(model, cfg.image_dtype) if memory else []
    extra_inputs = (
        [{"name": "position", "shape": ["N", 3], "dtype": "float64",
          "meaning": "probe position in base, m (the memory's motion input)"}]
        + [{"name": e["input"], "shape": e["shape"], "dtype": e["dtype"]} for e in state]
    ) if memory else []  # fmt: skip
    extra_outputs = [{"name": e["output"], "shape": e["shape"], "dtype": e["dtype"]} for e in state]
    return {
        "format": "onnx",
        "kind": kind,
        "file": onnx_path.name,
        "opset": cfg.opset,
        "inputs": [
            {
                "name": "image",
                "shape": ["N", 1, size, size],
                "dtype": cfg.image_dtype,
                "range": [0, 255],
                "layout": "row 0 = transducer face, columns along probe +x",
            },
            {
                "name": "orientation",
                "shape": ["N", 4],
                "dtype": "float32",
                "meaning": "[w, x, y, z] probe in base, unit, w >= 0",
            },
            {
                "name": "wrench",
                "shape": ["N", 6],
                "dtype": "float32",
                "meaning": "[fx, fy, fz, tx, ty, tz] on the probe in ft_sensor, N and N m",
            },
            *extra_inputs,
        ],
        "outputs": [
            {
                "name": out_name,
                "shape": out_shape,
                "dtype": "float32",
                "meaning": "[dpx, dpy, dpz, dow, dox, doy, doz] to execute over one control "
                f"period, {model.config.execution_scale:g} demonstration sample(s) of the hand's "
                "step (m, quaternion units)"
                + (
                    f", its rotation {model.config.rotation_scale:g} sample(s)"
                    if model.config.rotation_scale != model.config.execution_scale
                    else ""
                )
                if kind == "policy"
                else "probability that the state is an acceptable standard plane",
            },
            *extra_outputs,
        ],
        "state": state,
        "normalization": model.stats().to_dict(),
        "model_config": model.config.to_dict(),
        "num_parameters": model.num_parameters(kind),
        "weights_sha256": common.weights_hash(model),
        "onnx_sha256": _sha256(onnx_path),
        "checkpoint": ckpt,
        "onnxruntime_max_abs_diff": diff,
    }


def run(cfg: ExportConfig) -> dict[str, Any]:
    """Exports both graphs, checks them against torch, writes the sidecars. A policy
    checkpoint that is an ensemble directory (``us_train.rollout.ENSEMBLE_FILE``) is exported
    as one graph (``us_train.train.export_ensemble``), its quality graph from
    ``quality_checkpoint``."""
    from us_train.rollout import ENSEMBLE_FILE

    out = Path(cfg.out)
    ensemble = (Path(cfg.policy_checkpoint) / ENSEMBLE_FILE).is_file()
    if ensemble and not cfg.quality_checkpoint:
        raise ValueError(
            f"export: {cfg.policy_checkpoint} is an ensemble; give quality_checkpoint, the "
            "checkpoint whose quality network goes beside it"
        )
    qckpt = cfg.quality_checkpoint or cfg.policy_checkpoint
    results = {}
    for kind, ckpt in (("policy", cfg.policy_checkpoint), ("quality", qckpt)):
        path = out / f"{kind}.onnx"
        if kind == "policy" and ensemble:
            meta, diff = _export_ensemble(cfg, path)
        else:
            model = common.load_model(ckpt)
            export_model(model, kind, path, cfg.opset, cfg.image_dtype)
            diff = onnx_parity(model, kind, path, cfg.check_samples, cfg.seed, cfg.image_dtype)
            check_tolerance(path, diff, cfg)
            meta = sidecar(model, kind, path, cfg, diff, str(ckpt))
        common.write_json(out / f"{kind}.json", meta)
        results[kind] = {"path": str(path), "max_abs_diff": diff, "sha256": meta["onnx_sha256"]}
    return results


def check_tolerance(path: Path, diff: float, cfg: ExportConfig) -> None:
    """Fails the export where onnxruntime and torch differ by more than ``cfg.tolerance``."""
    if not diff <= cfg.tolerance:
        raise AssertionError(
            f"{path}: onnxruntime differs from torch by {diff:.3g} > {cfg.tolerance}"
        )


def _export_ensemble(cfg: ExportConfig, path: Path) -> tuple[dict[str, Any], float]:
    """The ensemble's policy graph at ``path``, checked: (its sidecar, the parity)."""
    from us_train.rollout import load_policy
    from us_train.train import export_ensemble

    ensemble = load_policy(cfg.policy_checkpoint)  # its members checked by the graph's export
    return export_ensemble.write(ensemble.members, path, cfg, cfg.policy_checkpoint, ensemble.gain)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Entry point of ``us-train export``."""
    p = argparse.ArgumentParser(prog="us-train export", description=__doc__)
    common.add_config_options(p, ExportConfig)
    p.add_argument("--policy", dest="policy_checkpoint", help="policy checkpoint directory")
    p.add_argument("--quality", dest="quality_checkpoint", help="quality checkpoint directory")
    p.add_argument("--out")
    p.add_argument("--opset", type=int)
    p.add_argument("--image-dtype", dest="image_dtype", choices=["float32", "uint8"])
    a = vars(p.parse_args(argv))
    path, sets = a.pop("config"), a.pop("set")
    res = run(common.load_config(ExportConfig, path, a, sets))
    for kind, r in res.items():
        print(f"{kind}: {r['path']} (onnxruntime max |diff| {r['max_abs_diff']:.2e})")
    return res


if __name__ == "__main__":
    main()
