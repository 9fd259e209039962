"""Can the image tell which side of the standard plane the probe is on (issue #16)? The breathing
policy's last failures sit a few millimetres across the plane, where the teacher would move back
and the policy does not. For N phantoms (breathing off), the probe is put at the standard plane
and at +-D mm from it along one probe axis (y: across the image plane; x: along the array, for
comparison) and the images compared, blurred past the speckle: the correlation of I(+D) - I(0)
with I(-D) - I(0) is +1 where both sides look alike (the sign is not in the image to first
order) and -1 where they are mirror images (it is); beside it, how much the image changes (RMS of
I(+D) - I(0), grey levels) and the kidney's visible section either side
(``Env.visible_fraction_at``).

``python plane_symmetry.py [N=20] [D_MM=2,4,6] [SIM=configs/demo/sim.toml]``
"""

from __future__ import annotations

import sys

import cv2
import numpy as np
import torch

import us_py
from us_train.policies.deng.modeling_deng import to_probe_frame

#: First held-out phantom.
FIRST = 1000
#: Zero-action control steps after the reset before the image is taken (the force loop presses
#: the probe to its setpoint; it moves ~0.3 mm along its own axis, not across the plane).
SETTLE_STEPS = 2
#: Gaussian blur (pixels, sigma) of the images before they are compared: a few speckle cells.
BLUR_PX = 4.0


def probe_axes(q: np.ndarray) -> np.ndarray:
    """The probe frame's axes in ``base`` as columns, for the orientation ``q`` [w, x, y, z]:
    row ``i`` is base axis ``i`` in the probe frame (``modeling_deng.to_probe_frame``)."""
    eye = torch.eye(3, dtype=torch.float64)
    return to_probe_frame(torch.as_tensor(q).expand(3, 4), eye).numpy()


def image_at(env: us_py.Env, seed: int, position: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The image with the probe put at ``position`` / ``q`` on phantom ``seed``, blurred: speckle
    decorrelates with any motion, the anatomy is what could tell the side."""
    env.reset(seed, 0, start_pose=(position, q))
    for _ in range(SETTLE_STEPS):  # the first image is rendered before the contact
        obs, _ = env.step(np.zeros(7))
    return cv2.GaussianBlur(np.asarray(obs["image"], np.float64), (0, 0), BLUR_PX)


def main(argv: list[str]) -> None:
    """Entry point."""
    n = int(argv[0]) if argv else 20
    offsets = [float(d) * 1e-3 for d in (argv[1] if len(argv) > 1 else "2,4,6").split(",")]
    sim = argv[2] if len(argv) > 2 else "configs/demo/sim.toml"
    env = us_py.Env(config_path=sim)
    rows: dict[tuple[str, float], list[tuple[float, ...]]] = {}
    for seed in range(FIRST, FIRST + n):
        env.reset(seed, 0)
        p, q = (np.asarray(a, np.float64) for a in env.standard_plane())
        r = probe_axes(q)
        centre = image_at(env, seed, p, q)
        noise = float(np.sqrt(((image_at(env, seed, p, q) - centre) ** 2).mean()))
        for axis, name in ((1, "y (across the plane)"), (0, "x (along the array)")):
            for d in offsets:
                ends = np.array([p + d * r[:, axis], p - d * r[:, axis]])
                a, b = ((image_at(env, seed, e, q) - centre).ravel() for e in ends)
                vis = env.visible_fraction_at(ends, np.array([q, q]))
                corr, change = float(np.corrcoef(a, b)[0, 1]), float(np.sqrt((a**2).mean()))
                rows.setdefault((name, d), []).append((corr, change, *map(float, vis)))
    print(f"{n} phantoms from {FIRST}, {sim}; re-rendering the same pose changes it by {noise:.2f}")
    for (name, d), v in rows.items():
        m = np.asarray(v).mean(axis=0)
        print(
            f"{name} +-{1e3 * d:.0f} mm: corr(I(+d) - I(0), I(-d) - I(0)) {m[0]:+.2f}, image "
            f"change RMS {m[1]:.1f} grey levels, visible section {m[2]:.3f} (+) / {m[3]:.3f} (-)"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
