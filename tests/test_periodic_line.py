"""Spectral-line test used to flag periodic loads the effect library has no model for."""

from __future__ import annotations

import numpy as np

from ev_gym.measured.residuals import periodic_line


def test_white_noise_has_no_line():
    rng = np.random.default_rng(1)
    ps = [periodic_line(rng.normal(0, 1000, 1800), 1.0)["p_value"] for _ in range(20)]
    assert min(ps) > 1e-3          # 20 draws: p is uniform under H0 (F test), min < 1e-3 has probability 2 %


def test_square_wave_in_noise_is_a_line_at_its_period():
    rng = np.random.default_rng(2)
    t = np.arange(1800.0)
    x = rng.normal(0, 1000, t.size) + 1000.0 * ((t % 120.0) < 60.0)
    line = periodic_line(x, 1.0)
    assert line["p_value"] < 1e-10 and abs(line["period_s"] - 120.0) < 5.0
    # band edges: a 10 s cycle (outside 20-300 s) is not searched
    y = rng.normal(0, 1000, t.size) + 1000.0 * ((t % 10.0) < 5.0)
    assert periodic_line(y, 1.0)["p_value"] > 1e-6


def test_p_value_is_calibrated_on_white_noise():
    """Under white noise the p-value is uniform: about 5 % of 400 draws below 0.05 (binomial SD 1.1 %)."""
    rng = np.random.default_rng(3)
    ps = np.array([periodic_line(rng.normal(0, 1, 1800), 1.0)["p_value"] for _ in range(400)])
    assert 0.02 < np.mean(ps < 0.05) < 0.085


def test_p_value_formula():
    """p = 1 - (1 - (1 + r/n)^-n)^M for the most significant of M bins, n = 30 continuum bins mid-band."""
    t = np.arange(3000.0)
    x = np.random.default_rng(4).normal(0, 1, t.size) + 0.2 * np.sin(2 * np.pi * t / 100.0)
    line = periodic_line(x, 1.0)
    r, m = line["ratio"], line["n_freq"]
    f = np.fft.rfftfreq(3000)
    assert m == int(np.sum((f >= 1 / 300) & (f <= 1 / 20))) and line["period_s"] == 100.0
    assert np.isclose(line["p_value"], 1 - (1 - (1 + r / 30) ** -30) ** m)
