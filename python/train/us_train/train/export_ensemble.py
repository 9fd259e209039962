"""ONNX export of an ensemble of policies with memory (a directory whose ``ensemble.json`` lists
the members, ``us_train.rollout.load_policy``): one graph that steps every member on the same
raw inputs, each with its own memory, and gives the mean of their raw actions times the
ensemble's gain, as ``us_train.rollout.EnsembleRunner`` runs them in Python. The runtime
(crates/us_infer) carries the members' state tensors like a single policy's, member ``i``'s
named with the prefix ``m{i}_`` (``m0_memory_images``, ``m0_memory_images_next``, ...), so the
Rust loop runs an ensemble without knowing it is one. ``us-train export --policy ENSEMBLE_DIR
--quality QUALITY`` writes it (the quality graph comes from its own checkpoint).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from us_train import common
from us_train.policies.deng import DengPolicy
from us_train.policies.deng.modeling_deng import MemoryExport
from us_train.train import export

#: Configuration keys every member must share: the graph has one image input and one action
#: meaning.
SHARED_KEYS = ("image_size", "execution_scale", "rotation_scale")


def member_prefix(i: int) -> str:
    """The prefix of member ``i``'s state tensors in the ensemble's graph."""
    return f"m{i}_"


def check_members(models: list[Any]) -> list[DengPolicy]:
    """The members, or a clear error where the ensemble cannot be one graph."""
    if not models:  # one member is a policy with a gain
        raise ValueError("ensemble export: no members; expected 1 or more")
    for i, m in enumerate(models):
        if not isinstance(m, DengPolicy):
            raise ValueError(f"ensemble export: member {i} is {type(m).__name__}; expected ours")
        if not m.uses_history or m.config.oracle:
            raise ValueError(
                f"ensemble export: member {i} has history_lag = {m.config.history_lag}, oracle "
                f"= {m.config.oracle}; expected policies with memory and without the oracle"
            )
        for k in SHARED_KEYS:
            a, b = getattr(models[0].config, k), getattr(m.config, k)
            if a != b:
                raise ValueError(f"ensemble export: member {i} has {k} = {b}, member 0 {a}")
    return models


class EnsembleExport(nn.Module):
    """Export wrapper: raw inputs, the probe position and every member's ``MemoryState``
    tensors (member after member) -> ``gain`` times the members' mean raw action and their next
    states."""

    def __init__(self, models: list[DengPolicy], gain: float = 1.0):
        super().__init__()
        self.members = nn.ModuleList(MemoryExport(m.cpu().eval()) for m in models)
        self.counts = [len(export.state_names(m)) for m in models]
        self.gain = float(gain)

    def forward(self, image, orientation, wrench, position, *states):
        """(gain x mean action (N, 7), *each member's next state tensors)."""
        actions, nxt, at = [], [], 0
        for member, k in zip(self.members, self.counts, strict=True):
            out = member(image, orientation, wrench, position, *states[at : at + k])
            actions.append(out[0])
            nxt.extend(out[1:])
            at += k
        mean = torch.stack(actions).mean(dim=0)
        return (mean if self.gain == 1.0 else self.gain * mean, *nxt)


def state_names(models: list[DengPolicy]) -> list[str]:
    """The state tensors of the ensemble's graph, in graph order."""
    return [member_prefix(i) + n for i, m in enumerate(models) for n in export.state_names(m)]


def initial_states(models: list[DengPolicy], n: int, image_dtype: str) -> list[torch.Tensor]:
    """Every member's reset state, in graph order (all zeros, as the runtime resets them)."""
    return [t for m in models for t in export.memory_state(m, n, image_dtype).tensors()]


def export_graph(
    models: list[DengPolicy],
    path: str | Path,
    opset: int = 17,
    image_dtype: str = "float32",
    gain: float = 1.0,
) -> Path:
    """Writes the ensemble's policy graph (its mean action times ``gain``) as an ONNX file."""
    models = check_members(models)
    wrapper = EnsembleExport(models, gain).eval()
    ex = export.sample_inputs(models[0], 2, 0, image_dtype)
    args = (
        *(torch.from_numpy(ex[k]) for k in (*export.INPUT_NAMES, "position")),
        *initial_states(models, 2, image_dtype),
    )
    names = state_names(models)
    inputs = [*export.INPUT_NAMES, "position", *names]
    outputs = ["action", *(s + export.NEXT for s in names)]
    return export.write_onnx(wrapper, args, path, inputs, outputs, opset)


@torch.no_grad()
def parity(
    models: list[DengPolicy],
    path: str | Path,
    n: int,
    seed: int,
    image_dtype: str,
    gain: float = 1.0,
) -> float:
    """Largest |torch - onnxruntime| over ``export.MEMORY_CHECK_STEPS`` steps from reset on
    ``n`` sample inputs (``export.moved_feeds``, as the single policy's check), every state output
    included; each side runs on its own state."""
    import onnxruntime as ort

    wrapper = EnsembleExport(models, gain).eval()
    feeds = export.sample_inputs(models[0], n, seed, image_dtype)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    names = state_names(models)
    torch_state = initial_states(models, n, image_dtype)
    onnx_state = {k: t.numpy() for k, t in zip(names, torch_state, strict=True)}
    worst = 0.0
    for t in range(export.MEMORY_CHECK_STEPS):
        step = export.moved_feeds(feeds, t)
        want = wrapper(*(torch.from_numpy(step[k]) for k in step), *torch_state)
        got = sess.run(None, {**step, **onnx_state})
        for g, w in zip(got, want, strict=True):
            if g.shape != tuple(w.shape):
                raise AssertionError(f"{path}: {g.shape} from onnxruntime, {tuple(w.shape)}")
            worst = max(worst, float(np.abs(g.astype(np.float64) - w.numpy()).max()))
        torch_state = list(want[1:])
        onnx_state = dict(zip(names, got[1:], strict=True))
    return worst


def write(
    models: list[DengPolicy], path: Path, cfg: export.ExportConfig, ckpt: str, gain: float = 1.0
) -> tuple[dict[str, Any], float]:
    """Writes the ensemble's policy graph at ``path`` and checks it against torch
    (``cfg.tolerance``): (its sidecar, the parity)."""
    export_graph(models, path, cfg.opset, cfg.image_dtype, gain)
    diff = parity(models, path, cfg.check_samples, cfg.seed, cfg.image_dtype, gain)
    export.check_tolerance(path, diff, cfg)
    return sidecar(models, path, cfg, diff, ckpt, gain), diff


def sidecar(
    models: list[DengPolicy],
    path: Path,
    cfg: export.ExportConfig,
    diff: float,
    ckpt: str,
    gain: float = 1.0,
) -> dict[str, Any]:
    """The JSON description of the ensemble's graph: member 0's, with every member's state
    (prefixed), the gain, the members' configs and a weights hash over all of them."""
    meta = export.sidecar(models[0], "policy", path, cfg, diff, ckpt)
    state = [
        {**s, "input": member_prefix(i) + s["input"], "output": member_prefix(i) + s["output"]}
        for i, m in enumerate(models)
        for s in export.state_specs(m, cfg.image_dtype)
    ]
    position = next(i for i in meta["inputs"] if i["name"] == "position")
    meta["inputs"] = [
        *meta["inputs"][: len(export.INPUT_NAMES)],
        position,
        *({"name": s["input"], "shape": s["shape"], "dtype": s["dtype"]} for s in state),
    ]
    meta["outputs"] = [
        {**meta["outputs"][0], "meaning": (f"{gain:g} x " if gain != 1.0 else "")
         + "the mean over the members of " + meta["outputs"][0]["meaning"]},
        *({"name": s["output"], "shape": s["shape"], "dtype": s["dtype"]} for s in state),
    ]  # fmt: skip
    meta["state"] = state
    meta["ensemble_gain"] = float(gain)
    meta["model_config"] = {"ensemble": [m.config.to_dict() for m in models]}
    meta["normalization"] = {"ensemble": [m.stats().to_dict() for m in models]}
    meta["num_parameters"] = sum(m.num_parameters("policy") for m in models)
    meta["weights_sha256"] = hashlib.sha256(
        "".join(common.weights_hash(m) for m in models).encode()
    ).hexdigest()
    return meta
