"""Training augmentation: B-mode frames (numpy: gain, small shifts, multiplicative
noise) and the wrench (noise on its lateral components).

The frames are 8-bit after log compression over ``dynamic_range_db``, so a receive-gain change
of g dB is an additive offset of g / dynamic_range_db * 255 grey levels. Speckle is kept: the
noise multiplies each pixel (bright grains scale, dark ones stay dark) instead of replacing or
blurring the texture that the network localises from.

Wrench noise fights a copycat policy. While the hand slides the probe, Coulomb friction
(about mu * 8 N = 1.6 N) points against the motion, so the lateral force and the torques it
makes tell the network which way the probe is already going. A behaviour-cloned policy then
learns "keep going" instead of "go to the kidney": measured on held-out demonstrations (80
demos, compact model), replacing the wrench by its mean dropped the cosine between predicted
and demonstrated dP from 0.93 to 0.53, while shuffling the images only dropped it to 0.90,
and in closed loop (2 Hz) the policy's direction on its own states had cosine 0.26 with the
sonographer's. Noise of the friction's size on fx, fy, tx, ty during training hides the motion
cue; the contact force fz, which says whether the probe couples, is left alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass
class AugmentConfig:
    """Strength of each augmentation; 0 disables that one."""

    #: Receive-gain change drawn uniformly in [-gain_db, gain_db], dB.
    gain_db: float = 3.0
    #: Log-compression range of the frames (configs/sim.toml probe.dynamic_range_db), dB.
    dynamic_range_db: float = 60.0
    #: Largest shift along the image rows (depth), pixels (integer shifts, zero fill).
    max_shift_px: int = 4
    #: Standard deviation of the log of the per-pixel multiplicative factor.
    speckle_sigma: float = 0.05
    #: Largest shift along the image columns (the array, probe +x), pixels. Default 0: the
    #: kidney's column is the policy's cue for the lateral action, so shifting the frame
    #: without changing the action label teaches it to ignore that cue (measured: see
    #: us_train.train.bc's module notes).
    max_lateral_shift_px: int = 0
    #: Standard deviation of the noise added to the lateral forces fx, fy, N.
    wrench_force_noise_n: float = 2.0
    #: Standard deviation of the noise added to the tilting torques tx, ty, N m.
    wrench_torque_noise_nm: float = 0.3

    def __post_init__(self) -> None:
        strengths = (
            self.gain_db, self.max_shift_px, self.speckle_sigma, self.max_lateral_shift_px,
            self.wrench_force_noise_n, self.wrench_torque_noise_nm,
        )  # fmt: skip
        if min(strengths) < 0:
            raise ValueError(f"AugmentConfig {self}: every strength must be >= 0")
        if self.dynamic_range_db <= 0:
            raise ValueError(
                f"AugmentConfig.dynamic_range_db = {self.dynamic_range_db}: expected > 0"
            )


#: Side of the bank of multiplicative noise factors that frames take random crops of.
_BANK_SIDE = 512


@lru_cache(maxsize=4)
def _noise_bank(sigma: float) -> np.ndarray:
    # Drawing 50k normals per frame costs ~1 ms; a random crop of one fixed lognormal field
    # (i.i.d. per pixel, so any crop has the same statistics) costs microseconds.
    rng = np.random.default_rng(0x5EC7)
    z = rng.standard_normal((_BANK_SIDE, _BANK_SIDE), dtype=np.float32)
    return np.exp(np.float32(sigma) * z)


@dataclass(frozen=True)
class ImageDraw:
    """One frame's augmentation draw: what ``augment_image`` takes from its generator."""

    #: Shift along the rows (depth) and the columns (the array), pixels.
    dy: int = 0
    dx: int = 0
    #: Corner of the crop of the speckle-noise bank.
    y0: int = 0
    x0: int = 0
    #: Grey levels added for the receive-gain change.
    gain_offset: float = 0.0


def draw_image_augmentation(
    rng: np.random.Generator, cfg: AugmentConfig, shape: tuple[int, int]
) -> ImageDraw:
    """Draws one frame's augmentation (the order of draws is part of the seeded contract)."""
    h, w = shape
    dy = dx = y0 = x0 = 0
    gain_offset = 0.0
    if cfg.max_shift_px > 0 or cfg.max_lateral_shift_px > 0:
        dy = int(rng.integers(-cfg.max_shift_px, cfg.max_shift_px + 1))
        dx = int(rng.integers(-cfg.max_lateral_shift_px, cfg.max_lateral_shift_px + 1))
    if cfg.speckle_sigma > 0:
        if h > _BANK_SIDE or w > _BANK_SIDE:
            raise ValueError(f"augment_image: frames up to {_BANK_SIDE} px per side, got {h}x{w}")
        y0 = int(rng.integers(0, _BANK_SIDE - h + 1))
        x0 = int(rng.integers(0, _BANK_SIDE - w + 1))
    if cfg.gain_db > 0:
        gain_offset = float(rng.uniform(-cfg.gain_db, cfg.gain_db) / cfg.dynamic_range_db * 255.0)
    return ImageDraw(dy, dx, y0, x0, gain_offset)


def apply_image_augmentation(
    frames: np.ndarray, draws: Sequence[ImageDraw], cfg: AugmentConfig
) -> np.ndarray:
    """Augmented copies of uint8 (N, H, W) frames, frame i by ``draws[i]``."""
    if frames.dtype != np.uint8 or frames.ndim != 3:
        raise ValueError(
            f"augment_image: expected uint8 (N, H, W) frames, got {frames.dtype} {frames.shape}"
        )
    if len(draws) != len(frames):
        raise ValueError(f"augment_image: {len(draws)} draws for {len(frames)} frames")
    n, h, w = frames.shape
    out = np.empty((n, h, w), np.uint8)
    bank = _noise_bank(float(cfg.speckle_sigma)) if cfg.speckle_sigma > 0 else None
    # One frame at a time through one float buffer that stays in cache; the operations and
    # their float32 rounding are those of the frame alone (shift, speckle, gain, +0.5, clip).
    buf = np.empty((h, w), np.float32)
    for i, d in enumerate(draws):
        # An integer shift with zero fill (the content moves by +dy rows, +dx columns).
        dst_y, src_y = slice(max(d.dy, 0), h + min(d.dy, 0)), slice(max(-d.dy, 0), h - max(d.dy, 0))
        dst_x, src_x = slice(max(d.dx, 0), w + min(d.dx, 0)), slice(max(-d.dx, 0), w - max(d.dx, 0))
        if d.dy or d.dx:
            buf.fill(0.0)
        src = frames[i, src_y, src_x]
        if bank is not None:
            crop = bank[d.y0 : d.y0 + h, d.x0 : d.x0 + w]
            np.multiply(src, crop[dst_y, dst_x], out=buf[dst_y, dst_x])
        else:
            buf[dst_y, dst_x] = src
        if cfg.gain_db > 0:
            buf += np.float32(d.gain_offset)
        buf += np.float32(0.5)
        np.clip(buf, 0, 255, out=buf)
        out[i] = buf
    return out


def augment_image(image: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig) -> np.ndarray:
    """Returns an augmented copy of a uint8 (H, W) B-mode frame."""
    if image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError(
            f"augment_image: expected a uint8 (H, W) frame, got {image.dtype} {image.shape}"
        )
    draw = draw_image_augmentation(rng, cfg, image.shape)
    return apply_image_augmentation(image[None], [draw], cfg)[0]


def augment_wrench(wrench: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig) -> np.ndarray:
    """Returns a copy of one [fx,fy,fz,tx,ty,tz] wrench with noise on fx, fy, tx, ty."""
    w = np.array(wrench, dtype=np.float32, copy=True)
    if w.shape != (6,):
        raise ValueError(f"augment_wrench: expected one (6,) wrench, got {w.shape}")
    w[0:2] += rng.normal(0.0, cfg.wrench_force_noise_n, 2).astype(np.float32)
    w[3:5] += rng.normal(0.0, cfg.wrench_torque_noise_nm, 2).astype(np.float32)
    return w
