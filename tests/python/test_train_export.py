"""ONNX export of policy and quality graphs: parity with torch through onnxruntime, sidecar."""

from __future__ import annotations

import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from test_train_model import _stats

from us_train import common
from us_train.policies.deng import DengConfig, DengPolicy
from us_train.train.export import ExportConfig, run, sample_inputs


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    m = DengPolicy(DengConfig.tiny(), _stats())
    # Non-trivial BatchNorm running statistics, so the exported eval-mode graph is tested.
    m.train()
    with torch.no_grad():
        for _ in range(3):
            m.features(
                torch.randint(0, 256, (8, 1, 224, 224)), torch.randn(8, 4), torch.randn(8, 6)
            )
    d = tmp_path_factory.mktemp("ckpt") / "model"
    common.save_model(d, m.eval())
    return d


@pytest.mark.parametrize("image_dtype", ["float32", "uint8"])
def test_export_matches_torch_and_writes_sidecars(checkpoint, tmp_path, image_dtype):
    out = tmp_path / "models"
    res = run(
        ExportConfig(policy_checkpoint=str(checkpoint), out=str(out), image_dtype=image_dtype)
    )
    model = common.load_model(checkpoint)
    for kind, out_name, width in (("policy", "action", 7), ("quality", "quality", 1)):
        path = out / f"{kind}.onnx"
        g = onnx.load(str(path))
        assert [i.name for i in g.graph.input] == ["image", "orientation", "wrench"]
        assert [o.name for o in g.graph.output] == [out_name]
        assert g.opset_import[0].version == 17
        assert res[kind]["max_abs_diff"] < 1e-4
        # Independent check at another batch size (the batch axis is dynamic).
        feeds = sample_inputs(model, 5, seed=42, image_dtype=image_dtype)
        got = ort.InferenceSession(str(path)).run(None, feeds)[0]
        t = [torch.from_numpy(feeds[k]) for k in ("image", "orientation", "wrench")]
        with torch.no_grad():
            want = (model.action(*t) if kind == "policy" else model.quality(*t)).numpy()
        assert got.shape == (5, width)
        np.testing.assert_allclose(got, want, atol=1e-4, rtol=0)
        meta = json.loads((out / f"{kind}.json").read_text())
        assert meta["inputs"][0]["dtype"] == image_dtype
        assert meta["outputs"][0]["name"] == out_name
        assert meta["weights_sha256"] == common.weights_hash(model)
        assert meta["normalization"]["wrench_mean"][2] == pytest.approx(8.0)
        assert meta["model_config"] == model.config.to_dict()
