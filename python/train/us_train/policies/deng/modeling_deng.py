"""The reference method's network: three branches -> 384-d feature -> action and quality heads.

Input normalisation lives inside the module as buffers, so an exported ONNX graph takes raw
inputs (image pixels 0..255, orientation [w,x,y,z], wrench [fx,fy,fz,tx,ty,tz] in N and N m)
and returns a raw action [dpx,dpy,dpz,dow,dox,doy,doz] (m, quaternion units per sample).

Memory (``history_lag`` = k > 0) as an explicit state: ``memory_step`` takes the observation,
the probe's position and a ``MemoryState`` (the last k observations' frames, positions and
orientations, how many steps were taken since reset, with ``history_since_start`` the
scan's first pose, with ``history_best_view`` the best view score so far and where it was
seen), and returns the action and the next state. Python's closed loop
(``DengPolicy.select_action``) and the exported ONNX graph (``MemoryExport``, run by
crates/us_infer) run this same function, so they act alike step by step. A zero state is the
state after reset: the first observation then fills the memory.

Quaternion hemisphere: a probe pointing down into the patient is a near half-turn from
``base``, so its quaternion has w ~ 0 and the boundary convention (w >= 0) flips the sign of
all four components now and then between two nearly equal poses. Inside the network the
orientation is put in the hemisphere of a fixed reference (``orientation_reference``, the
training split's mean orientation), and dO is predicted in that hemisphere and flipped back
with it on the way out, so neither the input nor the target jumps where the convention flips.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from us_train.policies.deng.configuration_deng import (
    ACTION_DIM,
    BEST_VIEW_DIM,
    DIRECTION_SCALE_M,
    MOTION_DIM,
    ORACLE_SCALE_M,
    ORIENTATION_DIM,
    START_SCALE_M,
    VIEW_LOGIT_CLAMP,
    VIEW_LOGIT_SCALE,
    WRENCH_DIM,
    DengConfig,
)

#: The batch keys (``us_train.data.DemoDataset``) the action path reads, in the argument order
#: of :meth:`DengPolicy.policy_features`.
BATCH_INPUTS = (
    "image", "orientation", "wrench", "prev_image", "motion", "oracle", "since_start", "best_view"
)  # fmt: skip

#: A standard deviation below this is treated as a constant input (divide by 1 instead).
_MIN_STD = 1e-8
#: Floor of an action dimension's std, as a fraction of the largest std of its group (dP or dO).
ACTION_STD_FLOOR = 0.1


def _floored_std(std: np.ndarray, groups: tuple[slice, ...]) -> np.ndarray:
    out = std.astype(np.float64).copy()
    for group in groups:
        out[group] = np.maximum(out[group], ACTION_STD_FLOOR * out[group].max())
    return out


def _floored_action_std(std: np.ndarray) -> np.ndarray:
    # A nearly constant action dimension (e.g. dpz, which the force loop owns, so demonstrators
    # hardly command it) would otherwise be divided by a tiny std and dominate the MSE with
    # micrometre noise. Flooring within each unit group keeps the loss in comparable units.
    return _floored_std(std, (slice(0, 3), slice(3, 7)))


@dataclass
class NormStats:
    """Input/target normalisation statistics, computed on the training split only."""

    image_mean: float = 0.5
    image_std: float = 0.25
    #: Unit quaternion [w,x,y,z] whose hemisphere orientations are put in (see module docs).
    orientation_reference: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    orientation_mean: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    orientation_std: list[float] = field(default_factory=lambda: [1.0] * ORIENTATION_DIM)
    wrench_mean: list[float] = field(default_factory=lambda: [0.0] * WRENCH_DIM)
    wrench_std: list[float] = field(default_factory=lambda: [1.0] * WRENCH_DIM)
    action_mean: list[float] = field(default_factory=lambda: [0.0] * ACTION_DIM)
    action_std: list[float] = field(default_factory=lambda: [1.0] * ACTION_DIM)
    #: The history branch's motion input (translation m, rotation vector rad, probe frame).
    motion_mean: list[float] = field(default_factory=lambda: [0.0] * MOTION_DIM)
    motion_std: list[float] = field(default_factory=lambda: [1.0] * MOTION_DIM)

    def __post_init__(self) -> None:
        dims = {
            "orientation_reference": ORIENTATION_DIM,
            "orientation_mean": ORIENTATION_DIM,
            "orientation_std": ORIENTATION_DIM,
            "wrench_mean": WRENCH_DIM,
            "wrench_std": WRENCH_DIM,
            "action_mean": ACTION_DIM,
            "action_std": ACTION_DIM,
            "motion_mean": MOTION_DIM,
            "motion_std": MOTION_DIM,
        }
        for name, dim in dims.items():
            v = [float(x) for x in getattr(self, name)]
            if len(v) != dim or not all(np.isfinite(v)):
                raise ValueError(f"NormStats.{name} = {v}: expected {dim} finite numbers")
            if name.endswith("_std"):
                v = [x if x > _MIN_STD else 1.0 for x in v]
            setattr(self, name, v)
        if not (np.isfinite(self.image_std) and self.image_std > _MIN_STD):
            self.image_std = 1.0
        ref = np.asarray(self.orientation_reference)
        if not np.linalg.norm(ref) > 0.5:
            raise ValueError(
                f"NormStats.orientation_reference = {ref.tolist()}: expected a unit quaternion"
            )
        self.orientation_reference = (ref / np.linalg.norm(ref)).tolist()

    @classmethod
    def from_arrays(
        cls,
        images: np.ndarray,
        orientation: np.ndarray,
        wrench: np.ndarray,
        action: np.ndarray,
        motion: np.ndarray | None = None,
    ) -> NormStats:
        """Statistics of training-split arrays; ``images`` is uint8 (N, H, W), scaled to [0, 1]."""
        # Pixel moments over a strided subsample: exact enough and O(1) memory for 1e5 frames.
        sub = images[:: max(1, len(images) // 2000)].astype(np.float64) / 255.0
        ref = mean_orientation(orientation)
        sign = hemisphere_sign_np(orientation, ref)
        o = orientation * sign
        a = np.array(action, dtype=np.float64, copy=True)
        a[:, 3:] *= sign
        return cls(
            image_mean=float(sub.mean()),
            image_std=float(sub.std()),
            orientation_reference=ref.tolist(),
            orientation_mean=o.mean(0).tolist(),
            orientation_std=o.std(0).tolist(),
            wrench_mean=wrench.mean(0).tolist(),
            wrench_std=wrench.std(0).tolist(),
            action_mean=a.mean(0).tolist(),
            action_std=_floored_action_std(a.std(0)).tolist(),
            **(
                {}
                if motion is None
                else {
                    "motion_mean": motion.mean(0).tolist(),
                    # Floored like the actions, within translation and within rotation.
                    "motion_std": _floored_std(motion.std(0), (slice(0, 3), slice(3, 6))).tolist(),
                }
            ),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> NormStats:
        """Inverse of :meth:`to_dict`."""
        return cls(**d)


def hemisphere_sign_np(orientation: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """(N, 1) of +1 / -1: the sign that puts each quaternion in ``reference``'s hemisphere."""
    return np.where(np.asarray(orientation) @ np.asarray(reference) < 0.0, -1.0, 1.0)[:, None]


def mean_orientation(orientation: np.ndarray) -> np.ndarray:
    """Mean unit quaternion of (N, 4) [w,x,y,z] samples, signs aligned first, w >= 0."""
    q = np.asarray(orientation, dtype=np.float64)
    ref = q[0] / np.linalg.norm(q[0])
    for _ in range(3):  # align to the running estimate, re-average: converges in one or two
        m = (q * hemisphere_sign_np(q, ref)).mean(0)
        ref = m / np.linalg.norm(m)
    return ref if ref[0] >= 0.0 else -ref


def _mlp(sizes: list[int], dropout: float, last_relu: bool) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or last_relu:
            layers.append(nn.ReLU(inplace=True))
            if dropout > 0 and i < len(sizes) - 2:
                layers.append(nn.Dropout(dropout))
    return nn.Sequential(*layers)


def _conv_stack(
    in_ch: int, layers: list[list[int]], downsample: int, pool: int, norm: str
) -> tuple[nn.Sequential, int]:
    """Average pool, then [out, kernel, stride, maxpool] convs, then an adaptive pool and a
    flatten; returns the stack and its flat output size."""
    convs: list[nn.Module] = []
    if downsample > 1:
        convs.append(nn.AvgPool2d(downsample))
    for out_ch, kernel, stride, maxpool in layers:
        convs.append(
            nn.Conv2d(in_ch, out_ch, kernel, stride, (kernel - 1) // 2, bias=norm == "none")
        )
        if norm == "batch":
            convs.append(nn.BatchNorm2d(out_ch))
        convs.append(nn.ReLU(inplace=True))
        if maxpool:
            convs.append(nn.MaxPool2d(2))
        in_ch = out_ch
    convs += [nn.AdaptiveAvgPool2d(pool), nn.Flatten()]
    return nn.Sequential(*convs), in_ch * pool * pool


def as_frames(image: Any) -> tuple[np.ndarray, bool]:
    """Image(s) -> (N, H, W) uint8 and whether a single frame was given.

    Accepts us_py's (H, W) / stacked (N, H, W) and the gym env's (H, W, 1) / (N, H, W, 1).
    """
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"observation image: expected uint8, got {img.dtype}")
    if img.ndim >= 3 and img.shape[-1] == 1:
        img = img[..., 0]
    if img.ndim == 2:
        return img[None], True
    if img.ndim == 3:
        return img, False
    raise ValueError(f"observation image: expected (H, W) or (N, H, W)[, 1], got {img.shape}")


def obs_tensors(
    obs: dict[str, Any], device: torch.device | str = "cpu"
) -> tuple[torch.Tensor, ...]:
    """An observation dict (single or stacked) -> (image (N,1,H,W) uint8, orientation, wrench)."""
    img, _ = as_frames(obs["image"])
    image = torch.from_numpy(np.ascontiguousarray(img)).unsqueeze(1).to(device)
    o = torch.as_tensor(np.atleast_2d(obs["orientation"]), dtype=torch.float32, device=device)
    w = torch.as_tensor(np.atleast_2d(obs["wrench"]), dtype=torch.float32, device=device)
    return image, o, w


def action_mse(
    pred: torch.Tensor,
    target: torch.Tensor,
    weights: torch.Tensor | None,
    huber_delta: float = 0.0,
) -> torch.Tensor:
    """Mean squared error over samples and action dimensions, optionally weighted per dim;
    ``huber_delta`` > 0: squared within that many normalised units of the label, linear
    beyond (twice the Huber loss, so small errors cost what they cost in the MSE and a label
    far outside the demonstrations' range pulls with a bounded gradient)."""
    if huber_delta > 0:
        err = 2.0 * F.huber_loss(pred, target, reduction="none", delta=huber_delta)
    else:
        err = (pred - target) ** 2
    if weights is None:
        return err.mean()
    return (err * weights.to(pred.device)).mean()


class DengPolicy(nn.Module):
    """Front network (image CNN, orientation MLP, wrench MLP, 128-d each) + two heads.

    Shaped like a LeRobot policy: ``forward(batch)`` returns the training loss of a batch
    (``us_train.data.DemoDataset`` keys) and its outputs; ``select_action(obs)`` the raw action
    to execute for a ``us_py`` observation, carrying the memory from call to call, and
    ``reset()`` forgets it (a new scan). ``action(image, orientation, wrench, ...)`` is the raw
    action of raw tensors (what the ONNX graph computes); ``quality(...)`` the probability
    that the state is an acceptable standard plane.
    """

    def __init__(self, config: DengConfig | None = None, stats: NormStats | None = None):
        super().__init__()
        self.config = config or DengConfig()
        cfg = self.config
        convs, flat = _conv_stack(
            1, cfg.image_convs, cfg.image_downsample, cfg.image_pool, cfg.norm
        )
        self.image_branch = nn.Sequential(
            *convs, _mlp([flat, *cfg.image_fc, cfg.feature_dim], cfg.dropout, last_relu=True)
        )
        self.orientation_branch = _mlp(
            [ORIENTATION_DIM, cfg.state_hidden, cfg.feature_dim], 0.0, last_relu=True
        )
        self.wrench_branch = _mlp(
            [WRENCH_DIM, cfg.state_hidden, cfg.feature_dim], 0.0, last_relu=True
        )
        joint = 3 * cfg.feature_dim
        self.history_image_branch: nn.Module | None = None
        self.history_motion_branch: nn.Module | None = None
        action_in = joint
        if cfg.history_lag > 0:
            # The frame pair at the image branch's resolution; half the feature width each
            # for what the image did and how the probe moved.
            pair, flat = _conv_stack(
                2, cfg.history_convs, cfg.image_downsample, cfg.image_pool, cfg.norm
            )
            half = cfg.feature_dim // 2
            self.history_image_branch = nn.Sequential(*pair, _mlp([flat, half], 0.0, True))
            motion_in = MOTION_DIM if cfg.history_motion == "full" else 3
            motion_in += cfg.since_start_dim
            motion_in += BEST_VIEW_DIM if cfg.history_best_view else 0
            self.history_motion_branch = _mlp([motion_in, cfg.state_hidden, half], 0.0, True)
            action_in += 2 * half
        self.oracle_branch: nn.Module | None = None
        if cfg.oracle:
            half = cfg.feature_dim // 2
            self.oracle_branch = _mlp([3, cfg.state_hidden, half], 0.0, True)
            action_in += half
        self.action_head = _mlp([action_in, *cfg.action_hidden, ACTION_DIM], cfg.dropout, False)
        self.offset_head: nn.Module | None = None
        if cfg.predicts_offset:
            self.offset_head = _mlp([action_in, cfg.state_hidden, 3], 0.0, False)
        self.quality_head = _mlp([joint, *cfg.quality_hidden, 1], cfg.dropout, False)
        self.view_scorer: DengPolicy | None = None
        if cfg.history_best_view:
            if cfg.view_scorer is None:
                raise ValueError(
                    "DengConfig: history_best_view = true without view_scorer: train it with "
                    "BCConfig.view_scorer_checkpoint, a quality network's checkpoint"
                )
            # Frozen: its weights come from the quality network and are never trained here.
            self.view_scorer = DengPolicy(DengConfig.from_dict(cfg.view_scorer))
            self.view_scorer.requires_grad_(False)
        # The closed loop's memory (``select_action``); not weights, not saved.
        self._memory: MemoryState | None = None
        #: The history inputs of the last ``select_action``: (previous frames (n, H, W), motion
        #: (n, 6), translation since the scan began (n, 3), best-view input (n, 5); each of
        #: the last two None for a memory that does not read it); None without a memory.
        self.last_inputs: (
            tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None] | None
        ) = None
        for name, dim in (
            ("orientation_reference", ORIENTATION_DIM),
            ("image_mean", 1),
            ("image_std", 1),
            ("orientation_mean", ORIENTATION_DIM),
            ("orientation_std", ORIENTATION_DIM),
            ("wrench_mean", WRENCH_DIM),
            ("wrench_std", WRENCH_DIM),
            ("action_mean", ACTION_DIM),
            ("action_std", ACTION_DIM),
            ("motion_mean", MOTION_DIM),
            ("motion_std", MOTION_DIM),
        ):
            self.register_buffer(name, torch.zeros(dim))
        self.set_stats(stats or NormStats())

    def train(self, mode: bool = True) -> DengPolicy:
        """``nn.Module.train``, except that a frozen view scorer stays in eval mode."""
        super().train(mode)
        if self.view_scorer is not None:
            self.view_scorer.eval()
        return self

    def view_logit(
        self, image: torch.Tensor, orientation: torch.Tensor, wrench: torch.Tensor
    ) -> torch.Tensor:
        """The best-view memory's score of a frame (N, 1): the frozen scorer's quality logit,
        clamped to +-``VIEW_LOGIT_CLAMP``."""
        if self.view_scorer is None:
            raise RuntimeError("view_logit: this policy has history_best_view = false")
        logit = self.view_scorer.quality_logit(image, orientation, wrench)
        return logit.clamp(-VIEW_LOGIT_CLAMP, VIEW_LOGIT_CLAMP)

    def set_stats(self, stats: NormStats) -> None:
        """Copies normalisation statistics into the module's buffers."""
        for name, value in stats.to_dict().items():
            buf = getattr(self, name)
            buf.copy_(torch.as_tensor(np.atleast_1d(value), dtype=buf.dtype))

    def stats(self) -> NormStats:
        """The normalisation statistics held in the buffers."""
        d = {}
        for f in dataclasses.fields(NormStats):
            v = getattr(self, f.name).detach().cpu().double().tolist()
            d[f.name] = v[0] if f.name.startswith("image_") else v
        return NormStats(**d)

    def front_modules(self) -> list[nn.Module]:
        """The shared front network (frozen while the quality head trains)."""
        return [self.image_branch, self.orientation_branch, self.wrench_branch]

    @property
    def uses_history(self) -> bool:
        """Whether the action head needs the previous frame and the motion since."""
        return self.config.history_lag > 0

    def _image_branch_on(self, branch: nn.Sequential, image: torch.Tensor) -> torch.Tensor:
        """``branch`` on raw 0..255 frames: (x / 255 - mean) / std is one multiply-add, and
        an average pool commutes with it, so the branch's leading pool runs first on the raw
        values and the multiply-add touches a pool's fraction of the pixels (1/16 at the
        compact model's 4x: this was the policy step's largest single cost on CPU)."""
        x = image.to(torch.float32)
        if isinstance(branch[0], nn.AvgPool2d):
            x, branch = branch[0](x), branch[1:]
        scale = 1.0 / (255.0 * self.image_std)
        return branch(x * scale - self.image_mean / self.image_std)

    def history_features(
        self,
        image: torch.Tensor,
        prev_image: torch.Tensor,
        motion: torch.Tensor,
        since_start: torch.Tensor | None = None,
        best_view: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The history branch's feature of the frame pair and the probe's motion since (and its
        translation since the scan began, (N, 3) m, with ``history_since_start``; the best-view
        input (N, 5) of ``best_view_input``, with ``history_best_view``)."""
        if self.history_image_branch is None or self.history_motion_branch is None:
            raise RuntimeError("history_features: this policy has no memory (history_lag = 0)")
        if image.dim() == 3:
            image = image.unsqueeze(1)
        if prev_image.dim() == 3:
            prev_image = prev_image.unsqueeze(1)
        pair = torch.cat([image, prev_image], dim=1)
        if self.config.history_motion == "direction":
            m = torch.tanh(motion[:, :3].to(torch.float32) / DIRECTION_SCALE_M)
        elif self.config.history_motion == "none":
            # Zero times the input, not a constant: the exported graph keeps its inputs.
            m = motion[:, :3].to(torch.float32) * 0.0
        else:
            m = (motion.to(torch.float32) - self.motion_mean) / self.motion_std
        if self.config.carries_start:
            if since_start is None:
                raise ValueError(
                    f"this policy has history_since_start = {self.config.history_since_start!r}: "
                    "give since_start, the probe's translation since the scan's first "
                    "observation (us_train.data.history)"
                )
            s = since_start[:, :3].to(torch.float32) / START_SCALE_M
            if self.config.history_since_start_clip_m > 0.0:
                c = self.config.history_since_start_clip_m / START_SCALE_M
                s = s.clamp(-c, c)
            if self.config.history_since_start == "distance":
                s = s.abs()
            elif self.config.history_since_start == "across":
                s = s[:, 1:2].abs()
            m = torch.cat([m, s], dim=1)
        if self.config.history_best_view:
            if best_view is None:
                raise ValueError(
                    "this policy has history_best_view = true: give best_view, the view score "
                    "now, its shortfall from the best and the way there (best_view_input)"
                )
            bv = best_view.to(torch.float32)
            m = torch.cat([m, bv[:, :2] / VIEW_LOGIT_SCALE, bv[:, 2:] / START_SCALE_M], dim=1)
        seen = self._image_branch_on(self.history_image_branch, pair)
        return torch.cat([seen, self.history_motion_branch(m)], dim=1)

    def policy_normalized(
        self,
        image: torch.Tensor,
        orientation: torch.Tensor,
        wrench: torch.Tensor,
        prev_image: torch.Tensor | None = None,
        motion: torch.Tensor | None = None,
        oracle: torch.Tensor | None = None,
        since_start: torch.Tensor | None = None,
        best_view: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The action (N, 7) in normalised units (what the MSE is computed on); ``oracle``
        (N, 3): the standard position in the probe frame, m (``DengConfig.oracle`` only);
        ``since_start`` (N, 3): the translation since the scan began, m
        (``DengConfig.history_since_start`` only); ``best_view`` (N, 5): ``best_view_input``
        (``DengConfig.history_best_view`` only)."""
        return self.action_head(
            self.policy_features(
                image, orientation, wrench, prev_image, motion, oracle, since_start, best_view
            )
        )

    def offset_normalized(self, policy_features: torch.Tensor) -> torch.Tensor:
        """The auxiliary head's guess (N, 3) of the standard position in the probe frame, over
        ``ORACLE_SCALE_M``, from :meth:`policy_features` (``offset_loss_weight`` > 0 only)."""
        if self.offset_head is None:
            raise RuntimeError("offset_normalized: this policy has offset_loss_weight = 0")
        return self.offset_head(policy_features)

    def policy_features(
        self,
        image: torch.Tensor,
        orientation: torch.Tensor,
        wrench: torch.Tensor,
        prev_image: torch.Tensor | None = None,
        motion: torch.Tensor | None = None,
        oracle: torch.Tensor | None = None,
        since_start: torch.Tensor | None = None,
        best_view: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The action head's input: the front feature, then the memory's and the oracle's
        where the policy has them (arguments as :meth:`policy_normalized`)."""
        f = self.features(image, orientation, wrench)
        if self.uses_history:
            if prev_image is None or motion is None:
                raise ValueError(
                    f"this policy has history_lag = {self.config.history_lag}: give prev_image "
                    "and motion (us_train.data.history)"
                )
            h = self.history_features(image, prev_image, motion, since_start, best_view)
            f = torch.cat([f, h], dim=1)
        if self.oracle_branch is not None:
            if oracle is None:
                raise ValueError(
                    "this policy has oracle = true: give oracle, the standard position in the "
                    "probe frame (VecEnv.ground_truth()['target_in_probe_m'])"
                )
            o = oracle.to(torch.float32) / ORACLE_SCALE_M
            f = torch.cat([f, self.oracle_branch(o)], dim=1)
        return f

    def hemisphere_sign(self, orientation: torch.Tensor) -> torch.Tensor:
        """(N, 1) of +1 / -1 putting each orientation in the reference's hemisphere."""
        dot = (orientation.to(torch.float32) * self.orientation_reference).sum(1, keepdim=True)
        return torch.where(dot < 0.0, -torch.ones_like(dot), torch.ones_like(dot))

    def _flip_d_o(self, action: torch.Tensor, sign: torch.Tensor) -> torch.Tensor:
        return torch.cat([action[:, :3], action[:, 3:] * sign], dim=1)

    def features(
        self, image: torch.Tensor, orientation: torch.Tensor, wrench: torch.Tensor
    ) -> torch.Tensor:
        """The concatenated 384-d feature of raw inputs; image (N,1,H,W) or (N,H,W), 0..255."""
        if image.dim() == 3:
            image = image.unsqueeze(1)
        o = orientation.to(torch.float32) * self.hemisphere_sign(orientation)
        o = (o - self.orientation_mean) / self.orientation_std
        w = (wrench.to(torch.float32) - self.wrench_mean) / self.wrench_std
        return torch.cat(
            [
                self._image_branch_on(self.image_branch, image),
                self.orientation_branch(o),
                self.wrench_branch(w),
            ],
            dim=1,
        )

    def action_normalized(self, features: torch.Tensor) -> torch.Tensor:
        """The action head's output in normalised units (what the MSE is computed on)."""
        return self.action_head(features)

    def normalize_action(self, action: torch.Tensor, orientation: torch.Tensor) -> torch.Tensor:
        """Raw action taken at ``orientation`` -> normalised units of the training split."""
        a = self._flip_d_o(action.to(torch.float32), self.hemisphere_sign(orientation))
        return (a - self.action_mean) / self.action_std

    def denormalize_action(self, action_n: torch.Tensor, orientation: torch.Tensor) -> torch.Tensor:
        """Normalised action -> raw action to take at ``orientation``."""
        a = action_n * self.action_std + self.action_mean
        return self._flip_d_o(a, self.hemisphere_sign(orientation))

    def action(
        self,
        image: torch.Tensor,
        orientation: torch.Tensor,
        wrench: torch.Tensor,
        prev_image: torch.Tensor | None = None,
        motion: torch.Tensor | None = None,
        oracle: torch.Tensor | None = None,
        since_start: torch.Tensor | None = None,
        best_view: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Raw action (N, 7) for raw inputs (and the history inputs when it has a memory, the
        oracle input when it is the oracle diagnostic), at the execution scale."""
        a_n = self.policy_normalized(
            image, orientation, wrench, prev_image, motion, oracle, since_start, best_view
        )
        cfg = self.config
        raw = self.denormalize_action(a_n, orientation)
        return scale_action(raw, cfg.execution_scale, cfg.rotation_scale)

    def forward(
        self,
        batch: dict[str, torch.Tensor],
        weights: torch.Tensor | None = None,
        huber_delta: float = 0.0,
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor | None]]:
        """The behaviour-cloning loss of a batch (``DemoDataset`` keys): the MSE of the
        normalised action against the label's (per dimension ``weights``, None = plain; Huber
        beyond ``huber_delta`` > 0, ``action_mse``), plus ``offset_loss_weight`` times the
        auxiliary head's MSE; and the outputs (``action_normalized`` (N, 7),
        ``offset_normalized`` (N, 3) or None without the head)."""
        f = self.policy_features(*(batch[k] for k in BATCH_INPUTS))
        pred = self.action_normalized(f)
        target = self.normalize_action(batch["action"], batch["orientation"])
        loss = action_mse(pred, target, weights, huber_delta)
        offset = None
        if self.offset_head is not None:
            offset = self.offset_normalized(f)
            target = batch["oracle"].to(torch.float32) / ORACLE_SCALE_M
            loss = loss + self.config.offset_loss_weight * F.mse_loss(offset, target)
        return loss, {"action_normalized": pred, "offset_normalized": offset}

    def reset(self) -> None:
        """Forgets the closed loop's memory (a new scan starts)."""
        self._memory = None
        self.last_inputs = None

    @torch.no_grad()
    def select_action(self, obs: dict[str, Any], truth: dict[str, Any] | None = None) -> np.ndarray:
        """The raw action(s) to execute now for a ``us_py`` observation (one state or stacked):
        (7,) for one env, (N, 7) for a batch. A policy with memory (``history_lag`` = k > 0)
        steps its ``MemoryState`` by ``memory_step``, the function the exported ONNX graph runs
        in Rust, and records what its history branch read in ``last_inputs``; ``truth``
        (``VecEnv.ground_truth()``) feeds the oracle diagnostic (``DengConfig.oracle``)."""
        self.eval()
        device = next(self.parameters()).device
        image, o, w = obs_tensors(obs, device)
        single = as_frames(obs["image"])[1]
        if not self.uses_history:
            extra = {}
            if self.config.oracle:
                if truth is None:
                    raise ValueError("an oracle policy acts on the ground truth: pass truth=")
                t = np.atleast_2d(np.asarray(truth["target_in_probe_m"], np.float32))
                extra["oracle"] = torch.from_numpy(t).to(device)
            a = self.action(image, o, w, **extra).cpu().numpy().astype(np.float64)
            return a[0] if single else a
        pos = torch.as_tensor(np.atleast_2d(np.asarray(obs["position"], np.float64)), device=device)
        if self._memory is None:
            self._memory = MemoryState.for_model(self, image.shape[0], torch.uint8, device)
        out = memory_step(self, image, o, w, pos, self._memory)
        self._memory = out.state

        def optional(t: torch.Tensor | None) -> np.ndarray | None:
            return None if t is None else t.cpu().numpy().astype(np.float32)

        self.last_inputs = (
            out.prev_image[:, 0].cpu().numpy(),
            out.motion.cpu().numpy().astype(np.float32),
            optional(out.since_start),
            optional(out.best_view),
        )
        a = out.action.cpu().numpy().astype(np.float64)
        return a[0] if single else a

    def quality_logit(
        self, image: torch.Tensor, orientation: torch.Tensor, wrench: torch.Tensor
    ) -> torch.Tensor:
        """Logit (N, 1) of the probability that the state is acceptable."""
        return self.quality_head(self.features(image, orientation, wrench))

    def quality(
        self, image: torch.Tensor, orientation: torch.Tensor, wrench: torch.Tensor
    ) -> torch.Tensor:
        """State quality q(s) in [0, 1], shape (N, 1)."""
        return torch.sigmoid(self.quality_logit(image, orientation, wrench))

    def num_parameters(self, part: str = "all") -> int:
        """Parameters of ``all``, ``front``, ``policy`` (front + action head) or ``quality``."""
        front = sum(p.numel() for m in self.front_modules() for p in m.parameters())
        action = sum(p.numel() for p in self.action_head.parameters())
        for branch in (
            self.history_image_branch,
            self.history_motion_branch,
            self.oracle_branch,
            self.view_scorer,  # runs with the policy (frozen)
        ):
            if branch is not None:
                action += sum(p.numel() for p in branch.parameters())
        quality = sum(p.numel() for p in self.quality_head.parameters())
        # The training-only offset head counts in "all", not in what runs.
        aux = sum(p.numel() for p in self.offset_head.parameters()) if self.offset_head else 0
        counts = {
            "all": front + action + quality + aux,
            "front": front,
            "policy": front + action,
            "quality": front + quality,
        }
        if part not in counts:
            raise ValueError(f"unknown part {part!r}: expected one of {sorted(counts)}")
        return counts[part]


def scale_action(
    action: torch.Tensor, scale: float, rotation_scale: float | None = None
) -> torch.Tensor:
    """``action`` (N, 7) as ``scale`` actions' worth: dP times ``scale``, and dO = [w, v] as
    [w, r v] rescaled to dO's norm, whose rotation angle is r times dO's to second order in
    the angle (a step's rotation is about a degree), r = ``rotation_scale`` (None: ``scale``);
    exactly undone by the reciprocals. The identity at 1 (so such a policy's graph is
    unchanged)."""
    r = scale if rotation_scale is None else rotation_scale
    if scale == 1.0 and r == 1.0:
        return action
    d_o = action[:, 3:]
    if r == 1.0:
        return torch.cat([action[:, :3] * scale, d_o], dim=1)
    scaled = torch.cat([d_o[:, :1], d_o[:, 1:] * r], dim=1)
    # Plain ops (no ReduceL2) so the exported graph stays within what tract runs.
    norm = (d_o * d_o).sum(1, keepdim=True).sqrt()
    scaled = scaled * (norm / (scaled * scaled).sum(1, keepdim=True).sqrt().clamp_min(1e-12))
    return torch.cat([action[:, :3] * scale, scaled], dim=1)


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product of [w,x,y,z] quaternions (..., 4)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def _conj(q: torch.Tensor) -> torch.Tensor:
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


def to_probe_frame(orientation: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``v`` (N, 3), a vector in ``base``, in the probe frame of the unit quaternions
    ``orientation`` (N, 4) [w,x,y,z] (probe in base)."""
    vq = torch.cat([torch.zeros_like(v[:, :1]), v], dim=1)
    return quat_mul(quat_mul(_conj(orientation), vq), orientation)[:, 1:]


def motion_in_probe_torch(
    p_prev: torch.Tensor, o_prev: torch.Tensor, p_now: torch.Tensor, o_now: torch.Tensor
) -> torch.Tensor:
    """(N, 6): the probe's translation from ``p_prev`` to ``p_now`` in the probe frame now, and
    the rotation from ``o_prev`` to ``o_now`` as a rotation vector in the probe frame (the one
    definition of the memory's motion input: the training data's ``us_train.data.history``
    and the exported graph both run it), in ops every ONNX runtime has. Positions (N, 3) are
    float64 so a millimetre step is not lost in the rounding of a half-metre position; the
    graph's quaternions (N, 4) are float32 (either sign)."""
    o_prev = o_prev / o_prev.norm(dim=1, keepdim=True)
    o_now = o_now / o_now.norm(dim=1, keepdim=True)
    dp = to_probe_frame(o_now, (p_now - p_prev).to(torch.float32))
    rel = quat_mul(_conj(o_now), o_prev)
    rel = rel * torch.where(
        rel[:, :1] < 0.0, -torch.ones_like(rel[:, :1]), torch.ones_like(rel[:, :1])
    )
    w, v = rel[:, :1], rel[:, 1:]
    s = v.norm(dim=1, keepdim=True)
    # 2 atan2(s, w) with w >= 0 (the short way round): atan of the ratio, no Atan2 in ONNX.
    angle = 2.0 * torch.atan(s / torch.clamp(w, min=1e-12))
    rotvec = -torch.where(s > 1e-12, v * angle / torch.clamp(s, min=1e-12), 2.0 * v)
    return torch.cat([dp, rotvec], dim=1)


@dataclass
class MemoryState:
    """What a policy with memory carries between control steps (batch N, lag k).

    ``images`` (N, k, H, W) in the image input's dtype, ``positions`` (N, k, 3) float64 m,
    ``orientations`` (N, k, 4) float32 [w,x,y,z]: the last k observations, oldest first;
    ``steps`` (N, 1) float32: steps taken since reset (0: empty, filled by the next step);
    with ``history_since_start``, also the scan's first observation's pose,
    ``start_position`` (N, 3) float64 m and ``start_orientation`` (N, 4) float32; with
    ``history_best_view``, the best view score since reset ``best_logit`` (N, 1) float32 and
    where the probe was when it was seen, ``best_position`` (N, 3) float64 m.
    """

    images: torch.Tensor
    positions: torch.Tensor
    orientations: torch.Tensor
    steps: torch.Tensor
    start_position: torch.Tensor | None = None
    start_orientation: torch.Tensor | None = None
    best_logit: torch.Tensor | None = None
    best_position: torch.Tensor | None = None

    #: Names of the four tensors as the ONNX graph's state inputs (outputs add ``_next``).
    NAMES = ("memory_images", "memory_positions", "memory_orientations", "memory_steps")
    #: Names of the two start-pose tensors of a policy with ``history_since_start``.
    START_NAMES = ("memory_start_position", "memory_start_orientation")
    #: Names of the two best-view tensors of a policy with ``history_best_view``.
    BEST_NAMES = ("memory_best_logit", "memory_best_position")

    @classmethod
    def zeros(
        cls,
        n: int,
        lag: int,
        size: int,
        image_dtype: torch.dtype = torch.uint8,
        device="cpu",
        since_start: bool = False,
        best_view: bool = False,
    ) -> MemoryState:
        """The state after reset (``since_start``: with the start-pose tensors; ``best_view``:
        with the best-view tensors)."""
        start = (
            (
                torch.zeros(n, 3, dtype=torch.float64, device=device),
                torch.zeros(n, 4, dtype=torch.float32, device=device),
            )
            if since_start
            else (None, None)
        )
        best = (
            (
                torch.zeros(n, 1, dtype=torch.float32, device=device),
                torch.zeros(n, 3, dtype=torch.float64, device=device),
            )
            if best_view
            else (None, None)
        )
        return cls(
            torch.zeros(n, lag, size, size, dtype=image_dtype, device=device),
            torch.zeros(n, lag, 3, dtype=torch.float64, device=device),
            torch.zeros(n, lag, 4, dtype=torch.float32, device=device),
            torch.zeros(n, 1, dtype=torch.float32, device=device),
            *start,
            *best,
        )

    @classmethod
    def for_model(
        cls, model: DengPolicy, n: int, image_dtype: torch.dtype = torch.uint8, device="cpu"
    ) -> MemoryState:
        """The state after reset of ``model``'s memory."""
        cfg = model.config
        return cls.zeros(
            n,
            cfg.history_lag,
            cfg.image_size,
            image_dtype,
            device,
            cfg.carries_start,
            cfg.history_best_view,
        )

    @staticmethod
    def names_for(config: DengConfig) -> tuple[str, ...]:
        """The state tensors' names of a memory configured by ``config``, in graph order."""
        return (
            MemoryState.NAMES
            + (MemoryState.START_NAMES if config.carries_start else ())
            + (MemoryState.BEST_NAMES if config.history_best_view else ())
        )

    @classmethod
    def from_tensors(cls, config: DengConfig, tensors: tuple[torch.Tensor, ...]) -> MemoryState:
        """The state of the tensors in ``names_for(config)`` order (the export's inputs)."""
        names = cls.names_for(config)
        if len(tensors) != len(names):
            raise ValueError(f"MemoryState: {len(tensors)} tensors for the state {names}")
        t = dict(zip(names, tensors, strict=True))
        return cls(
            *(t[k] for k in cls.NAMES),
            *(t.get(k) for k in cls.START_NAMES),
            *(t.get(k) for k in cls.BEST_NAMES),
        )

    def tensors(self) -> tuple[torch.Tensor, ...]:
        """The tensors in ``names_for`` order (the start pose, then the best view, when
        carried)."""
        out: tuple[torch.Tensor, ...] = (self.images, self.positions, self.orientations, self.steps)
        if self.start_position is not None and self.start_orientation is not None:
            out = (*out, self.start_position, self.start_orientation)
        if self.best_logit is not None and self.best_position is not None:
            out = (*out, self.best_logit, self.best_position)
        return out


@dataclass
class MemoryStep:
    """One step of a policy with memory: the action, the next state, and the history inputs
    the action head saw (the training data's ``prev_images``, ``motion`` and ``since_start``)."""

    action: torch.Tensor
    state: MemoryState
    prev_image: torch.Tensor
    motion: torch.Tensor
    #: The translation since the scan's first observation (N, 3), m (None without it).
    since_start: torch.Tensor | None = None
    #: The best-view input (N, 5) of ``best_view_input`` (None without it).
    best_view: torch.Tensor | None = None


def best_view_input(
    logit: torch.Tensor,
    best_logit: torch.Tensor,
    position: torch.Tensor,
    orientation: torch.Tensor,
    best_position: torch.Tensor,
) -> torch.Tensor:
    """The best-view memory's input (N, 5): the view score now (N, 1), how far it is below the
    best so far, and the translation from the probe (``position`` (N, 3) float64 m, at
    ``orientation`` (N, 4) [w,x,y,z]) to where the best was seen, in the probe frame, m. The
    one definition: the training data (``us_train.data.history.episode_best_view``) and the
    exported graph both run it."""
    o = orientation.to(torch.float32)
    o = o / o.norm(dim=1, keepdim=True)
    to_best = to_probe_frame(o, (best_position - position).to(torch.float32))
    return torch.cat([logit, best_logit - logit, to_best], dim=1)


def memory_step(
    model: DengPolicy,
    image: torch.Tensor,
    orientation: torch.Tensor,
    wrench: torch.Tensor,
    position: torch.Tensor,
    state: MemoryState,
) -> MemoryStep:
    """The action of a policy with memory for raw inputs (image (N, 1, H, W)), and its next
    state: the history input is the observation k steps ago (the first one before k steps have
    passed), as ``us_train.data.history`` defines it for the demonstrations."""
    n, lag = image.shape[0], state.images.shape[1]
    fresh = state.steps < 0.5  # (N, 1): a reset state, filled with this observation
    frame = image.to(state.images.dtype)
    imgs = torch.where(
        fresh[:, :, None, None], frame.expand(n, lag, *frame.shape[2:]), state.images
    )
    pos = torch.where(fresh[:, :, None], position[:, None, :].expand(n, lag, 3), state.positions)
    ori32 = orientation.to(torch.float32)
    oris = torch.where(fresh[:, :, None], ori32[:, None, :].expand(n, lag, 4), state.orientations)
    prev_image = imgs[:, :1]
    motion = motion_in_probe_torch(pos[:, 0], oris[:, 0], position, ori32)
    start_p, start_o, since_start = state.start_position, state.start_orientation, None
    if start_p is not None and start_o is not None:
        start_p = torch.where(fresh, position, start_p)
        start_o = torch.where(fresh, ori32, start_o)
        since_start = motion_in_probe_torch(start_p, start_o, position, ori32)[:, :3]
    best_q, best_p, best_view = state.best_logit, state.best_position, None
    if best_q is not None and best_p is not None:
        q = model.view_logit(image, orientation, wrench)
        # The best so far includes this frame (ties: the newer pose), as the data's running max.
        better = fresh | (q >= best_q)
        best_q = torch.where(better, q, best_q)
        best_p = torch.where(better, position, best_p)
        best_view = best_view_input(q, best_q, position, ori32, best_p)
    action = model.action(
        image, orientation, wrench, prev_image, motion, since_start=since_start,
        best_view=best_view,
    )  # fmt: skip
    nxt = MemoryState(
        torch.cat([imgs[:, 1:], frame], dim=1),
        torch.cat([pos[:, 1:], position[:, None, :]], dim=1),
        torch.cat([oris[:, 1:], ori32[:, None, :]], dim=1),
        state.steps + 1.0,
        start_p,
        start_o,
        best_q,
        best_p,
    )
    return MemoryStep(action, nxt, prev_image, motion, since_start, best_view)


class PolicyExport(nn.Module):
    """Export wrapper: raw inputs -> raw action, named as in the ONNX contract."""

    def __init__(self, model: DengPolicy):
        super().__init__()
        self.model = model

    def forward(self, image, orientation, wrench):
        """Raw action (N, 7) of raw inputs."""
        return self.model.action(image, orientation, wrench)


class MemoryExport(nn.Module):
    """Export wrapper of a policy with memory: raw inputs, the probe position and the
    ``MemoryState`` tensors -> the raw action and the next state's tensors."""

    def __init__(self, model: DengPolicy):
        super().__init__()
        self.model = model

    def forward(self, image, orientation, wrench, position, *state_tensors):
        """(action (N, 7), *next state tensors) of raw inputs and a state (the tensors of
        ``MemoryState.names_for``, in that order)."""
        state = MemoryState.from_tensors(self.model.config, state_tensors)
        out = memory_step(self.model, image, orientation, wrench, position, state)
        return (out.action, *out.state.tensors())


class QualityExport(nn.Module):
    """Export wrapper: raw inputs -> state quality q(s) in [0, 1]."""

    def __init__(self, model: DengPolicy):
        super().__init__()
        self.model = model

    def forward(self, image, orientation, wrench):
        """q(s) (N, 1) of raw inputs."""
        return self.model.quality(image, orientation, wrench)
