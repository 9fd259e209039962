"""How well a policy's first action points the sonographer's way on the demonstrations' own path
(issue #17, the Diffusion Policy row): ``python peer_direction.py CHECKPOINT [CHECKPOINT ...]``
walks the first 40 of the evaluation's held-out scans (``EvalConfig.scan_list``: phantoms
1000-1039, start seed 20210) 8 steps each with the
ground-truth sonographer's action and, at every state, compares each policy's action with it:
the median cosine of the dP directions and the median |dP| (README)."""

from __future__ import annotations

import os
import sys

import numpy as np
import torch


def main(argv: list[str]) -> None:
    """Entry point."""
    import us_py
    from us_train.rollout import load_policy, make_runner
    from us_train.train.eval import EvalConfig

    torch.set_num_threads(2)
    seed = int(os.environ.get("SEED", "0"))
    torch.manual_seed(seed)  # a diffusion policy samples its plans (SEED)
    runners = [make_runner(load_policy(p)) for p in argv]
    env = us_py.Env(config_path="configs/demo/sim.toml")
    cos = [[] for _ in argv]
    size = [[] for _ in argv]
    for phantom, start in EvalConfig(scans=40).scan_list():
        obs = env.reset(phantom, start)
        for r in runners:
            r.reset()
        for _ in range(8):
            expert = env.sonographer_action()
            for i, r in enumerate(runners):
                a = np.asarray(r.act(obs))[:3]
                cos[i].append(
                    a @ expert[:3] / (np.linalg.norm(a) * np.linalg.norm(expert[:3]) + 1e-12)
                )
                size[i].append(np.linalg.norm(a))
            obs, *_ = env.step(expert)
    for p, c, s in zip(argv, cos, size, strict=True):
        mm = np.median(s) * 1e3
        print(f"{p}: direction cosine median {np.median(c):.2f}, |dP| median {mm:.2f} mm")


if __name__ == "__main__":
    main(sys.argv[1:])
