"""Training augmentation: B-mode frames (numpy/OpenCV: gain, small shifts, multiplicative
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

from dataclasses import dataclass
from functools import lru_cache

import cv2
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


def augment_image(image: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig) -> np.ndarray:
    """Returns an augmented copy of a uint8 (H, W) B-mode frame."""
    if image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError(
            f"augment_image: expected a uint8 (H, W) frame, got {image.dtype} {image.shape}"
        )
    out = image.astype(np.float32)
    if cfg.max_shift_px > 0 or cfg.max_lateral_shift_px > 0:
        dy = rng.integers(-cfg.max_shift_px, cfg.max_shift_px + 1)
        dx = rng.integers(-cfg.max_lateral_shift_px, cfg.max_lateral_shift_px + 1)
        if dx or dy:
            m = np.float32([[1, 0, dx], [0, 1, dy]])
            h, w = image.shape
            out = cv2.warpAffine(
                out, m, (w, h), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT
            )
    if cfg.speckle_sigma > 0:
        bank = _noise_bank(float(cfg.speckle_sigma))
        h, w = out.shape
        if h > _BANK_SIDE or w > _BANK_SIDE:
            raise ValueError(f"augment_image: frames up to {_BANK_SIDE} px per side, got {h}x{w}")
        y0, x0 = rng.integers(0, _BANK_SIDE - h + 1), rng.integers(0, _BANK_SIDE - w + 1)
        out *= bank[y0 : y0 + h, x0 : x0 + w]
    if cfg.gain_db > 0:
        out += np.float32(rng.uniform(-cfg.gain_db, cfg.gain_db) / cfg.dynamic_range_db * 255.0)
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def augment_wrench(wrench: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig) -> np.ndarray:
    """Returns a copy of one [fx,fy,fz,tx,ty,tz] wrench with noise on fx, fy, tx, ty."""
    w = np.array(wrench, dtype=np.float32, copy=True)
    if w.shape != (6,):
        raise ValueError(f"augment_wrench: expected one (6,) wrench, got {w.shape}")
    w[0:2] += rng.normal(0.0, cfg.wrench_force_noise_n, 2).astype(np.float32)
    w[3:5] += rng.normal(0.0, cfg.wrench_torque_noise_nm, 2).astype(np.float32)
    return w
