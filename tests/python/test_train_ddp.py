"""Data-parallel behaviour cloning: torchrun with 2 CPU ranks (gloo) == one process."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
from conftest import synthetic_episode
from safetensors.numpy import load_file

from us_train import common
from us_train.data import save_episode_npz
from us_train.policies.deng import DengConfig, DengPolicy
from us_train.train import bc


def test_two_rank_ddp_matches_one_process_with_the_same_global_batch(tmp_path):
    data = tmp_path / "data"
    for s in range(5):  # 4 training episodes = 240 samples = 7 global batches of 32 per epoch
        save_episode_npz(data / f"ep{s}.npz", synthetic_episode(100 + s))
    model = DengConfig.tiny().to_dict() | {"norm": "none"}  # BatchNorm statistics are per rank
    cfg = {
        "data": [str(data)], "model": model, "epochs": 2, "batch_size": 32, "seed": 0,
        "device": "cpu", "num_threads": 1, "plots": False, "dump_rank_params": True,
        "augment": True,  # augmentation draws depend on (seed, epoch, index), not on the rank
    }  # fmt: skip
    ddp_cfg = tmp_path / "ddp.json"
    ddp_cfg.write_text(json.dumps(cfg | {"out": str(tmp_path / "ddp")}))
    env = os.environ | {"OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
         "-m", "us_train.bc", "--config", str(ddp_cfg)],
        capture_output=True, text=True, timeout=240, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-4000:]
    r0 = load_file(str(tmp_path / "ddp" / "rank0_params.safetensors"))
    r1 = load_file(str(tmp_path / "ddp" / "rank1_params.safetensors"))
    assert r0.keys() == r1.keys()
    for k in r0:
        np.testing.assert_array_equal(r0[k], r1[k], err_msg=f"ranks disagree on {k}")
    results = json.loads((tmp_path / "ddp" / "results.json").read_text())
    assert results["world_size"] == 2

    single = bc.run(common.config_from_dict(bc.BCConfig, cfg | {"out": str(tmp_path / "one")}))
    assert single["world_size"] == 1
    one = load_file(str(tmp_path / "one" / "rank0_params.safetensors"))
    for k in r0:
        # Same samples per global step and averaged gradients: equal up to float reordering.
        np.testing.assert_allclose(r0[k], one[k], atol=2e-5, rtol=0, err_msg=k)
    # ...and training did move the weights well beyond that tolerance.
    common.seed_everything(0)  # what bc.run does before it builds the model
    init = {k: v.numpy() for k, v in DengPolicy(DengConfig.from_dict(model)).state_dict().items()}
    assert max(float(np.abs(one[k] - init[k]).max()) for k in one) > 1e-2
    assert abs(results["final_train_loss"] - single["final_train_loss"]) < 1e-4
    assert abs(results["final_val_loss"] - single["final_val_loss"]) < 1e-4
