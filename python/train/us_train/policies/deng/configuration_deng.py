"""Configuration of the Deng et al. (2021) policy: a compact default and the paper-sized variant."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

#: Feature width of each of the three front-network branches (reference method: 128).
BRANCH_FEATURES = 128

#: Inputs of the policy, as the reference method defines the state s = (X, O, F).
IMAGE_SIZE = 224
ORIENTATION_DIM = 4
WRENCH_DIM = 6
ACTION_DIM = 7
#: The memory's motion input: translation (3, m) and rotation vector (3, rad), probe frame.
MOTION_DIM = 6
#: Translation (m) at which the ``"direction"`` motion input is tanh(1) = 0.76 of saturated.
DIRECTION_SCALE_M = 5e-4
#: The memory's since-start input (``DengConfig.history_since_start``) is the translation since
#: the scan's first observation divided by this, m: the searching hand's longest wrong-way
#: sweep (us_sim::sonographer::SEARCH_MAX_M, 15 mm) reads 1.5.
START_SCALE_M = 0.01
#: Values of ``DengConfig.history_motion``.
HISTORY_MOTIONS = ("full", "direction", "none")
#: Values of ``DengConfig.history_since_start``.
SINCE_START_INPUTS = ("off", "translation", "distance", "across")
#: The best-view input (``DengConfig.history_best_view``): the view score now, how far below
#: the best of the scan it is, and the translation to where the best was seen (probe frame).
BEST_VIEW_DIM = 5
#: The view score is the quality network's logit clamped to +-this, read divided by
#: ``VIEW_LOGIT_SCALE``. The demo's network on 80 searching demonstrations (2026-12-22): median
#: logit 6.2 within 2 mm of the plane (across it), -0.8 at 2-4 mm, -3.3 at 4-7, -5.0 at 7-10,
#: -7.7 at 15-20; its 10th percentile 20-30 mm away is -13, where it tells nothing more.
VIEW_LOGIT_CLAMP = 12.0
#: See ``VIEW_LOGIT_CLAMP``.
VIEW_LOGIT_SCALE = 4.0
#: The oracle input (``DengConfig.oracle``): the standard position in the probe frame, m,
#: divided by this (the training starts' 1-3 cm become 1-3).
ORACLE_SCALE_M = 0.01


def _compact_convs() -> list[list[int]]:
    # After a 4x average pool (224 -> 56 px, ~2.9 mm per pixel over a 16 cm deep image; the
    # kidney spans tens of pixels), strided convs do the work of pooling: 56 -> 28 -> 14.
    # Single-channel convs at high resolution are the slowest layers on CPU (their weight
    # gradient vectorises badly): pooling 4x instead of 2x doubled training throughput
    # (measured 210 -> 420 samples/s on one shared core).
    return [[16, 3, 2, 0], [32, 3, 2, 0], [64, 3, 1, 0]]


@dataclass
class DengConfig:
    """Architecture of the three-branch front network and its two heads.

    ``image_downsample`` average-pools the image by that factor before the convs (1 = off).
    ``image_convs`` lists the image branch's convolutions as ``[out_channels, kernel, stride,
    maxpool]`` (``maxpool`` = 1 appends a 2x2 max-pool); every conv pads by ``(kernel - 1) // 2``.
    The conv stack ends in ``AdaptiveAvgPool2d(image_pool)``, whose output size must divide the
    spatial size it receives (the legacy ONNX exporter refuses other ratios).
    """

    image_size: int = IMAGE_SIZE
    image_downsample: int = 4
    image_convs: list[list[int]] = field(default_factory=_compact_convs)
    image_pool: int = 7
    image_fc: list[int] = field(default_factory=list)
    feature_dim: int = BRANCH_FEATURES
    state_hidden: int = 64
    action_hidden: list[int] = field(default_factory=lambda: [256])
    quality_hidden: list[int] = field(default_factory=lambda: [128])
    norm: str = "batch"
    dropout: float = 0.0
    #: Memory (0 = the reference's single frame): the action head also sees the image of
    #: ``history_lag`` actions ago stacked with the current one, and the probe's motion since
    #: (``us_train.data.history``); the quality head keeps the reference's inputs.
    history_lag: int = 0
    #: What the history branch reads of the probe's motion: ``"full"`` the translation and
    #: rotation vector; ``"direction"`` only which way the probe went (``tanh`` of the
    #: translation over ``DIRECTION_SCALE_M``, saturating within a millimetre), so the action
    #: cannot copy its own past speed (a timid step would shrink the next, down to a halt);
    #: ``"none"`` nothing of it (the input stays in the graph, read as zeros), so the action
    #: cannot copy the way it has been going either: what moved must be seen in the frame pair.
    history_motion: str = "full"
    #: Convolutions of the history branch over the stacked frame pair, as ``image_convs``.
    history_convs: list[list[int]] = field(default_factory=lambda: [[16, 3, 2, 0], [32, 3, 2, 0]])
    #: The history branch also reads where the probe is relative to where the scan began, so
    #: "I have swept 15 mm and seen nothing" is something it can see (a pair of frames 4
    #: actions apart cannot tell how far a sweep over an empty image has gone): ``"off"``;
    #: ``"translation"``, the translation since the first observation (probe frame now, over
    #: ``START_SCALE_M``); ``"distance"``, its absolute value per axis, how far but not which
    #: way, so the action cannot copy the way the scan has been going; ``"across"``, that
    #: distance across the image plane alone (probe y, the axis a search sweeps), without the
    #: along-array and depth distances.
    history_since_start: str = "off"
    #: Where the since-start input stops growing, m (0 = nowhere): each axis is clamped to
    #: +-this, so a scan that has gone further than any demonstration (a start beyond the
    #: training range) reads as one at the edge of the range, not as an input never seen.
    history_since_start_clip_m: float = 0.0
    #: The memory also keeps the best view of the scan (a sonographer remembers where the
    #: image was best and goes back there when it gets worse): every frame is scored by a
    #: frozen copy of the reference's state-quality network, and the history branch reads the
    #: score now, how far it is below the best since reset, and the translation from the probe
    #: to where that best was seen (probe frame now, over ``START_SCALE_M``). One frame pair
    #: cannot tell a section shrinking because the probe passed the plane from one shrinking on
    #: the way in; the best view can.
    history_best_view: bool = False
    #: The scorer of ``history_best_view``: the quality network's own ``DengConfig`` as a dict
    #: (its weights are this policy's ``view_scorer.*`` tensors); filled in by the trainer from
    #: ``BCConfig.view_scorer_checkpoint``, saved with every checkpoint.
    view_scorer: dict[str, Any] | None = None
    #: Diagnostic only (issue #13 item 4): the action head also reads the ground truth, where
    #: the standard position lies in the probe frame (``VecEnv.ground_truth()``'s
    #: ``target_in_probe_m``), which no deployed policy has. Trained and evaluated like the
    #: reference's network, it measures how much of the gap to the sonographer is perception.
    oracle: bool = False
    #: Auxiliary task, training only (privileged information, as in "learning by cheating",
    #: Chen et al. 2019): a head on the action head's input predicts where the standard
    #: position lies in the probe frame (the oracle's quantity over ``ORACLE_SCALE_M``), and its
    #: MSE times this weight joins the action loss, so the features must localise the plane.
    #: 0 = off. The exported graph leaves the head out: what runs reads the image as before.
    #: The target is each phantom's plane at rest (``us_train.data.oracle``), as for the oracle:
    #: train it on breath-held demonstrations. The training loss reported includes the term.
    offset_loss_weight: float = 0.0
    #: What one action covers when it runs: the network learns the hand's step over one
    #: demonstration sample (10 Hz, ``sim.sample_rate_hz``) and the loop executes it over one
    #: control period (2 Hz), so at 1 the policy moves at a fifth of the hand's speed. The raw
    #: action is this many samples' worth: dP times it, dO's rotation angle times it (to second
    #: order in the angle, ``scale_action``). Training is unaffected (the loss is on the
    #: sample's action); the exported graph and every closed loop execute the scaled action.
    execution_scale: float = 1.0
    #: The rotation's own execution scale (dO's angle times it), where it should differ from
    #: the translation's; None = ``execution_scale`` for both.
    rotation_execution_scale: float | None = None

    def __post_init__(self) -> None:
        if self.norm not in ("batch", "none"):
            raise ValueError(f"DengConfig.norm = {self.norm!r}: expected 'batch' or 'none'")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"DengConfig.dropout = {self.dropout}: expected a number in [0, 1)")
        if self.image_downsample < 1 or self.image_size % self.image_downsample:
            raise ValueError(
                f"DengConfig.image_downsample = {self.image_downsample}: expected a divisor "
                f"of image_size {self.image_size}"
            )
        for i, layer in enumerate(self.image_convs):
            if len(layer) != 4 or min(layer[:3]) < 1 or layer[3] not in (0, 1):
                raise ValueError(
                    f"DengConfig.image_convs[{i}] = {layer}: expected [out_channels>=1, "
                    "kernel>=1, stride>=1, maxpool in {0, 1}]"
                )
        if self.history_motion not in HISTORY_MOTIONS:
            raise ValueError(
                f"DengConfig.history_motion = {self.history_motion!r}: expected one of "
                f"{', '.join(map(repr, HISTORY_MOTIONS))}"
            )
        if self.history_lag < 0:
            raise ValueError(f"DengConfig.history_lag = {self.history_lag}: expected >= 0")
        if self.history_since_start not in SINCE_START_INPUTS:
            raise ValueError(
                f"DengConfig.history_since_start = {self.history_since_start!r}: expected one "
                f"of {SINCE_START_INPUTS}"
            )
        if not self.history_since_start_clip_m >= 0.0:
            raise ValueError(
                f"DengConfig.history_since_start_clip_m = {self.history_since_start_clip_m}: "
                "expected >= 0 (0 = no clamp)"
            )
        if self.history_since_start_clip_m > 0.0 and not self.carries_start:
            raise ValueError(
                f"DengConfig.history_since_start_clip_m = {self.history_since_start_clip_m} with "
                "history_since_start = 'off': there is no since-start input to clamp; expected "
                "0 or a since-start input"
            )
        if self.carries_start and self.history_lag == 0:
            raise ValueError(
                f"DengConfig: history_since_start = {self.history_since_start!r} needs a memory "
                "(history_lag > 0); expected history_lag >= 1"
            )
        if self.history_best_view and self.history_lag == 0:
            raise ValueError(
                "DengConfig: history_best_view = true needs a memory (history_lag > 0); "
                "expected history_lag >= 1"
            )
        if self.view_scorer is not None:
            scorer = DengConfig.from_dict(self.view_scorer)
            if scorer.history_lag or scorer.oracle or scorer.view_scorer is not None:
                raise ValueError(
                    "DengConfig.view_scorer: expected the config of a stateless quality "
                    "network (history_lag = 0, no oracle, no scorer of its own)"
                )
        if self.oracle and self.history_lag > 0:
            raise ValueError(
                "DengConfig: oracle = true with history_lag > 0: the oracle diagnostic is the "
                "reference's single frame plus the ground truth; expected history_lag = 0"
            )
        if not 0.0 <= self.offset_loss_weight < float("inf"):
            raise ValueError(
                f"DengConfig.offset_loss_weight = {self.offset_loss_weight}: expected a finite "
                "number >= 0 (0 = no auxiliary offset head)"
            )
        if self.oracle and self.offset_loss_weight > 0:
            raise ValueError(
                "DengConfig: oracle = true with offset_loss_weight > 0: the oracle reads the "
                "offset the auxiliary head would predict; expected offset_loss_weight = 0"
            )
        if not 0.0 < self.execution_scale <= 10.0:
            raise ValueError(
                f"DengConfig.execution_scale = {self.execution_scale}: expected a number in "
                "(0, 10] (samples of the hand's step one action covers; 1 = one sample)"
            )
        r = self.rotation_execution_scale
        if r is not None and not 0.0 < r <= 10.0:
            raise ValueError(
                f"DengConfig.rotation_execution_scale = {r}: expected a number in (0, 10] or "
                "none (the same as execution_scale)"
            )
        side = self.conv_output_size()
        if side < self.image_pool or side % self.image_pool != 0:
            raise ValueError(
                f"DengConfig.image_pool = {self.image_pool} does not divide the conv stack's "
                f"output size {side}x{side} (image_size {self.image_size}); the legacy ONNX "
                "exporter needs an adaptive pool whose output divides its input"
            )

    @property
    def since_start_dim(self) -> int:
        """Width of the since-start input (0 without one)."""
        return {"off": 0, "across": 1}.get(self.history_since_start, 3)

    @property
    def rotation_scale(self) -> float:
        """How many samples' worth of rotation one action executes."""
        r = self.rotation_execution_scale
        return self.execution_scale if r is None else r

    @property
    def carries_start(self) -> bool:
        """Whether the memory keeps the scan's start pose (``history_since_start`` is not off)."""
        return self.history_since_start != "off"

    @property
    def predicts_offset(self) -> bool:
        """Whether the policy has the auxiliary offset head (``offset_loss_weight`` > 0)."""
        return self.offset_loss_weight > 0

    @property
    def needs_plane(self) -> bool:
        """Whether training needs each phantom's standard-plane position (oracle or offset)."""
        return self.oracle or self.predicts_offset

    def conv_output_size(self) -> int:
        """Side length of the image branch's feature map before the adaptive pool."""
        side = self.image_size // self.image_downsample
        for _, kernel, stride, pool in self.image_convs:
            side = (side + 2 * ((kernel - 1) // 2) - kernel) // stride + 1
            if pool:
                side //= 2
        return side

    @classmethod
    def compact(cls) -> DengConfig:
        """Default: small enough to train on a laptop CPU, same structure as the paper."""
        return cls()

    @classmethod
    def paper(cls) -> DengConfig:
        """Paper-sized variant: a VGG-16 image branch with two 4096-wide FC layers.

        The reference network had 127,424,519 parameters; this one has about 1.35e8 (see
        ``DengPolicy.num_parameters``) — the size is not the point, the structure is.
        """
        vgg = [
            [64, 3, 1, 0], [64, 3, 1, 1],
            [128, 3, 1, 0], [128, 3, 1, 1],
            [256, 3, 1, 0], [256, 3, 1, 0], [256, 3, 1, 1],
            [512, 3, 1, 0], [512, 3, 1, 0], [512, 3, 1, 1],
            [512, 3, 1, 0], [512, 3, 1, 0], [512, 3, 1, 1],
        ]  # fmt: skip
        return cls(
            image_downsample=1,
            image_convs=vgg,
            image_pool=7,
            image_fc=[4096, 4096],
            state_hidden=128,
            action_hidden=[512],
            quality_hidden=[512],
        )

    @classmethod
    def tiny(cls) -> DengConfig:
        """Smallest useful network, for tests and smoke runs."""
        return cls(
            image_downsample=4,
            image_convs=[[8, 3, 2, 0], [16, 3, 2, 0]],
            image_pool=7,
            state_hidden=32,
            action_hidden=[64],
            quality_hidden=[32],
        )

    @classmethod
    def preset(cls, name: str) -> DengConfig:
        """Named presets: ``compact``, ``paper`` or ``tiny``."""
        presets = {"compact": cls.compact, "paper": cls.paper, "tiny": cls.tiny}
        if name not in presets:
            raise ValueError(f"unknown model preset {name!r}: expected one of {sorted(presets)}")
        return presets[name]()

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (saved beside every checkpoint)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DengConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error naming them."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(
                f"unknown DengConfig keys {unknown}: expected a subset of {sorted(known)}"
            )
        return cls(**d)
