"""Export of the policy and the state-quality network to ONNX, checked with onnxruntime.

Legacy TorchScript exporter (``dynamo=False``), opset 17, model in eval mode; tract (used by
the Rust runtime, crates/us_infer) runs Conv/BatchNorm/Relu/Gemm/Concat/AveragePool from it.
Each graph takes raw inputs and gives raw outputs (normalisation is inside the graph):

    image        (N, 1, 224, 224)  float32 pixel values 0..255 (or uint8 with image_dtype)
    orientation  (N, 4)            float32 [w, x, y, z], probe in base
    wrench       (N, 6)            float32 [fx, fy, fz, tx, ty, tz] in ft_sensor, N and N m
    -> action    (N, 7)            float32 [dpx, dpy, dpz, dow, dox, doy, doz] per sample
    -> quality   (N, 1)            float32 q(s) in [0, 1]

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
from us_train.policies.deng.modeling_deng import PolicyExport, QualityExport

INPUT_NAMES = ["image", "orientation", "wrench"]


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
    """Plausible raw inputs: random frames, unit quaternions (w >= 0), wrenches near the stats."""
    rng = np.random.default_rng(seed)
    size = model.config.image_size
    img = rng.integers(0, 256, (n, 1, size, size)).astype(np.uint8)
    st = model.stats()
    q = np.asarray(st.orientation_mean) + rng.normal(0, 1, (n, 4)) * np.asarray(st.orientation_std)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    w = np.asarray(st.wrench_mean) + rng.normal(0, 1, (n, 6)) * np.asarray(st.wrench_std)
    return {
        "image": img if image_dtype == "uint8" else img.astype(np.float32),
        "orientation": q.astype(np.float32),
        "wrench": w.astype(np.float32),
    }


def export_model(
    model: DengPolicy, kind: str, path: str | Path, opset: int = 17, image_dtype: str = "float32"
) -> Path:
    """Writes ``kind`` (``policy`` or ``quality``) of ``model`` as an ONNX file."""
    if kind not in ("policy", "quality"):
        raise ValueError(f"export kind {kind!r}: expected 'policy' or 'quality'")
    if kind == "policy" and model.uses_history:
        # The ONNX contract (and us_infer) take one frame; a graph without the history
        # inputs would silently act as another policy.
        raise NotImplementedError(
            f"export of a policy with memory (history_lag = {model.config.history_lag}) is not "
            "supported yet: the ONNX contract has no previous-frame and motion inputs; export "
            "a single-frame policy (history_lag = 0)"
        )
    model = model.cpu().eval()
    wrapper = (PolicyExport if kind == "policy" else QualityExport)(model).eval()
    ex = sample_inputs(model, 2, 0, image_dtype)
    args = tuple(torch.from_numpy(ex[k]) for k in INPUT_NAMES)
    output = "action" if kind == "policy" else "quality"
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # the legacy exporter is on purpose
        torch.onnx.export(
            wrapper,
            args,
            str(path),
            dynamo=False,
            opset_version=opset,
            input_names=INPUT_NAMES,
            output_names=[output],
            dynamic_axes={name: {0: "N"} for name in [*INPUT_NAMES, output]},
            do_constant_folding=True,
        )
    import onnx

    onnx.checker.check_model(onnx.load(str(path)))
    return path


def onnx_parity(
    model: DengPolicy, kind: str, path: str | Path, n: int, seed: int, image_dtype: str
) -> float:
    """Largest |torch - onnxruntime| over ``n`` sample inputs."""
    import onnxruntime as ort

    model = model.cpu().eval()
    feeds = sample_inputs(model, n, seed, image_dtype)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run(None, feeds)[0]
    with torch.no_grad():
        t = [torch.from_numpy(feeds[k]) for k in INPUT_NAMES]
        want = (model(*t) if kind == "policy" else model.quality(*t)).numpy()
    if got.shape != want.shape:
        raise AssertionError(f"{path}: onnxruntime output {got.shape}, torch {want.shape}")
    return float(np.abs(got - want).max())


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def sidecar(
    model: DengPolicy, kind: str, onnx_path: Path, cfg: ExportConfig, diff: float, ckpt: str
) -> dict[str, Any]:
    """The JSON description of one exported graph."""
    size = model.config.image_size
    out_name, out_shape = ("action", ["N", 7]) if kind == "policy" else ("quality", ["N", 1])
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
        ],
        "outputs": [
            {
                "name": out_name,
                "shape": out_shape,
                "dtype": "float32",
                "meaning": "[dpx, dpy, dpz, dow, dox, doy, doz] per sample (m, quaternion units)"
                if kind == "policy"
                else "probability that the state is an acceptable standard plane",
            }
        ],
        "normalization": model.stats().to_dict(),
        "model_config": model.config.to_dict(),
        "num_parameters": model.num_parameters(kind),
        "weights_sha256": common.weights_hash(model),
        "onnx_sha256": _sha256(onnx_path),
        "checkpoint": ckpt,
        "onnxruntime_max_abs_diff": diff,
    }


def run(cfg: ExportConfig) -> dict[str, Any]:
    """Exports both graphs, checks them against torch, writes the sidecars."""
    out = Path(cfg.out)
    qckpt = cfg.quality_checkpoint or cfg.policy_checkpoint
    results = {}
    for kind, ckpt in (("policy", cfg.policy_checkpoint), ("quality", qckpt)):
        model = common.load_model(ckpt)
        path = export_model(model, kind, out / f"{kind}.onnx", cfg.opset, cfg.image_dtype)
        diff = onnx_parity(model, kind, path, cfg.check_samples, cfg.seed, cfg.image_dtype)
        if not diff <= cfg.tolerance:
            raise AssertionError(
                f"{path}: onnxruntime differs from torch by {diff:.3g} > {cfg.tolerance}"
            )
        meta = sidecar(model, kind, path, cfg, diff, str(ckpt))
        common.write_json(out / f"{kind}.json", meta)
        results[kind] = {"path": str(path), "max_abs_diff": diff, "sha256": meta["onnx_sha256"]}
    return results


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Entry point of ``us-train export``."""
    p = argparse.ArgumentParser(prog="us-train export", description=__doc__)
    p.add_argument("--config", help="TOML or JSON file of ExportConfig keys")
    p.add_argument("--policy", dest="policy_checkpoint", help="policy checkpoint directory")
    p.add_argument("--quality", dest="quality_checkpoint", help="quality checkpoint directory")
    p.add_argument("--out")
    p.add_argument("--opset", type=int)
    p.add_argument("--image-dtype", dest="image_dtype", choices=["float32", "uint8"])
    a = vars(p.parse_args(argv))
    res = run(common.load_config(ExportConfig, a.pop("config"), a))
    for kind, r in res.items():
        print(f"{kind}: {r['path']} (onnxruntime max |diff| {r['max_abs_diff']:.2e})")
    return res


if __name__ == "__main__":
    main()
