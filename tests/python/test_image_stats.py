"""Image statistics from Python: the raw envelope and TGC on/off of ``us_py.Env`` on real
rendered phantoms, checked the way the renderer's own Rust tests check them
(crates/us_sim/tests/ultrasound.rs)."""

from __future__ import annotations

import numpy as np
import pytest
import tomllib

import us_py  # noqa: E402  (required: make py-bindings builds it)

#: Fully developed speckle: the envelope is Rayleigh distributed, mean/std = 1.91 (Wagner et al.
#: 1983, "Statistics of speckle in ultrasound B-scans", IEEE Trans. Sonics Ultrason. 30:156),
#: and 20 log10 of it has std (pi / sqrt(24)) x 20 / ln 10 = 5.57 dB (the std of the log of a
#: Rayleigh variable); both in shared/DESIGN.md "Known facts".
RAYLEIGH_MEAN_OVER_STD = 1.91
RAYLEIGH_LOG_STD_DB = 5.57


def _windows(env: np.ndarray, geometry: dict, size: int = 8):
    """Square windows of lines x samples, 2.5-12.5 cm deep and clear of the fan's edges."""
    nl, ns = geometry["n_lines"], geometry["n_samples"]
    for a in range(10, nl - 10 - size, size):
        for b in range(ns * 5 // 32, ns * 25 // 32 - size, size):
            yield env[a : a + size, b : b + size].astype(np.float64)


def test_envelope_of_rendered_phantoms_has_rayleigh_speckle():
    env = us_py.Env()
    snr, log_std = [], []
    for seed in range(4):
        obs = env.reset(seed, seed)
        e = env.envelope()
        g = env.envelope_geometry()
        assert e.dtype == np.float32 and e.shape == (g["n_lines"], g["n_samples"])
        assert g["line_angle_rad"].shape == (g["n_lines"],)
        assert np.all(np.diff(g["depth_m"]) > 0) and g["depth_m"][-1] < 0.16
        assert np.all(np.isfinite(e)) and e.min() >= 0.0
        # It is the envelope of the image last returned: rendering again changes nothing.
        np.testing.assert_array_equal(env.envelope(), e)
        assert obs["image"].any()
        for w in _windows(e, g):
            snr.append(w.mean() / w.std())
            log_std.append((20.0 * np.log10(np.maximum(w, 1e-30))).std())
    # Medians over windows (tissue boundaries and the capsule's specular echo are outliers).
    # 8 x 8 windows of correlated speckle bias both a little; measured 1.87-1.99 / 5.3-5.6 dB.
    assert np.median(snr) == pytest.approx(RAYLEIGH_MEAN_OVER_STD, abs=0.12)
    assert np.median(log_std) == pytest.approx(RAYLEIGH_LOG_STD_DB, abs=0.4)


def test_tgc_switch_scales_the_envelope_by_the_compensated_attenuation():
    on = us_py.Env()
    off = us_py.Env(config_toml="[probe]\ntgc = false\n")
    assert on.tgc and not off.tgc
    assert tomllib.loads(off.config_toml)["probe"]["tgc"] is False
    obs_on, obs_off = on.reset(2, 5), off.reset(2, 5)
    e_on, e_off = on.envelope(), off.envelope()
    g = on.envelope_geometry()
    # TGC undoes TGC_DB_PER_CM_MHZ one way, so twice that in dB of amplitude over the round
    # trip: a gain of 10**(2 a f d / 20) at depth d cm.
    gain = 10.0 ** (us_py.TGC_DB_PER_CM_MHZ * g["frequency_mhz"] * g["depth_m"] * 100.0 / 10.0)
    seen = e_off > 1e-6
    ratio = e_on[seen] / np.broadcast_to(gain, e_on.shape)[seen]
    np.testing.assert_allclose(ratio, e_off[seen], rtol=1e-4)
    assert gain[-1] > 10.0, "deep samples are compensated by more than 20 dB"
    # The B-mode images differ the same way: without TGC the deep half is darker.
    deep = slice(112, 200)
    assert obs_off["image"][deep].mean() < obs_on["image"][deep].mean() - 10.0
    # Switching at run time gives the config's images, and the config follows.
    on.set_tgc(False)
    assert not on.tgc and tomllib.loads(on.config_toml)["probe"]["tgc"] is False
    np.testing.assert_array_equal(on.envelope(), e_off)
    on.set_tgc(True)
    np.testing.assert_array_equal(on.envelope(), e_on)


def test_tgc_config_key_rejects_a_non_switch_by_name():
    with pytest.raises(ValueError, match=r"probe\.tgc.*expected true"):
        us_py.Env(config_toml='[probe]\ntgc = "off"\n')
