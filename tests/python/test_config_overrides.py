"""``--set KEY=VALUE`` on every training command: dotted keys into nested tables, TOML values,
and errors that name the key."""

from __future__ import annotations

import argparse

import pytest

from us_train import common
from us_train.policies.deng import DengConfig
from us_train.train.bc import BCConfig
from us_train.train.dagger import DaggerConfig


def _parse(cls, argv):
    p = argparse.ArgumentParser()
    common.add_config_options(p, cls)
    p.add_argument("--lr", type=float)
    a = vars(p.parse_args(argv))
    path, sets = a.pop("config"), a.pop("set")
    return common.load_config(cls, path, a, sets)


def test_dotted_keys_reach_into_the_model_table_of_the_file(tmp_path):
    f = tmp_path / "bc.toml"
    f.write_text("model = { history_lag = 4, execution_scale = 2.0 }\nepochs = 8\nlr = 1e-3\n")
    argv = ["--config", str(f), "--set", "model.history_motion=direction", "--set", "epochs=3",
            "--set", "augment=false", "--lr", "5e-4"]  # fmt: skip
    cfg = _parse(BCConfig, argv)
    m = cfg.model_config()
    # The file's keys stay, the set one joins them, every other field is the compact default.
    assert (m.history_lag, m.execution_scale, m.history_motion) == (4, 2.0, "direction")
    assert m.image_convs == DengConfig.compact().image_convs
    assert (cfg.epochs, cfg.augment, cfg.lr) == (3, False, 5e-4)


def test_a_model_named_by_preset_becomes_that_preset_before_a_key_is_set():
    cfg = _parse(BCConfig, ["--set", "model=tiny", "--set", "model.history_lag=2"])
    assert cfg.model_config() == DengConfig(**{**DengConfig.tiny().to_dict(), "history_lag": 2})
    # No model in the file either: the field's own default preset.
    assert _parse(BCConfig, ["--set", "model.dropout=0.1"]).model_config().image_convs == (
        DengConfig.compact().image_convs
    )


def test_values_are_toml_and_bare_words_are_strings():
    cfg = _parse(
        DaggerConfig,
        ["--set", "teacher=sonographer",
         "--set", "action_loss_weights=[1, 1, 1, 0.5, 0.5, 0.5, 0.5]",
         "--set", "beta=0.25", "--set", "sim_config='configs/a b.toml'"],
    )  # fmt: skip
    assert cfg.teacher == "sonographer" and cfg.beta == 0.25
    assert cfg.action_loss_weights == [1, 1, 1, 0.5, 0.5, 0.5, 0.5]
    assert cfg.sim_config == "configs/a b.toml"


def test_bad_sets_name_what_is_wrong():
    with pytest.raises(ValueError, match=r"unknown DaggerConfig keys \['round'\]"):
        _parse(DaggerConfig, ["--set", "round=4"])
    with pytest.raises(ValueError, match=r"unknown DaggerConfig keys \['model'\]"):
        _parse(DaggerConfig, ["--set", "model.history_lag=4"])  # its model is the checkpoint's
    with pytest.raises(ValueError, match=r"unknown DengConfig keys \['history_lags'\]"):
        _parse(BCConfig, ["--set", "model.history_lags=4"])
    with pytest.raises(ValueError, match="expected KEY=VALUE"):
        _parse(BCConfig, ["--set", "epochs"])
    with pytest.raises(ValueError, match="epochs is 8, not a table"):
        _parse(BCConfig, ["--set", "epochs=8", "--set", "epochs.x=1"])
    with pytest.raises(ValueError, match="DaggerConfig.beta = 2"):
        _parse(DaggerConfig, ["--set", "beta=2"])
