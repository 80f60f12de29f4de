"""OCV anchored to the TUM i3's measured rest voltages (ev_gym.fitting.ocv_anchor, table set i3_60ah_tum)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from ev_gym.fitting import ocv_anchor as oa
from ev_gym.model.tables import BATTERY_DATA_DIR, load_cell_tables

SET_DIR = BATTERY_DATA_DIR / "i3_60ah_tum"


def _trip(current_a, voltage_v=None, soc=None):
    n = len(current_a)
    return SimpleNamespace(name="T", time_s=np.arange(n, dtype=float), dt_s=1.0,
                           battery_current_a=np.asarray(current_a, float),
                           battery_voltage_v=np.full(n, 380.0) if voltage_v is None else np.asarray(voltage_v, float),
                           soc=np.linspace(0.8, 0.7, n) if soc is None else soc, battery_temp_c=np.full(n, 15.0),
                           ambient_temp_c=np.full(n, 10.0))


def test_rest_points_are_trip_start_and_ends_of_long_low_current_runs():
    # 0..2 low (trip start), 3..9 driving, 10..34 low (25 s: a rest), 35..39 driving, 40..49 low (10 s: too short)
    cur = np.r_[np.full(3, 2.0), np.full(7, 80.0), np.full(25, -3.0), np.full(5, 50.0), np.full(10, 1.0)]
    pts = oa.rest_points(_trip(cur))
    assert [(p.time_s, p.rest_s) for p in pts] == [(0.0, float("inf")), (34.0, 25.0)]
    assert pts[1].current_a == -3.0 and pts[1].temp_c == 15.0
    assert oa.rest_points(_trip(np.r_[np.full(3, 30.0), np.full(30, 1.0)]))[0].time_s == 32.0   # no start point


def test_rest_ocv_adds_the_ohmic_drop_of_the_rest_current():
    tab = load_cell_tables("i3_60ah")
    p = oa.RestPoint(trip="T", time_s=0.0, rest_s=30.0, soc=0.5, temp_c=25.0, voltage_v=370.0, current_a=4.0)
    r0_cell = tab.lookup(0.5, 25.0)["R0 [Ohm]"]
    assert oa.rest_ocv_v([p], tab)[0] == pytest.approx(370.0 + 4.0 * 96 * r0_cell, rel=1e-12)


def test_anchor_recovers_a_known_soc_correction():
    """Rest points made from the base OCV plus a known piecewise-linear correction on the knots (V per cell):
    the fit returns it where the points are, and the rest-point RMSE drops to ~0."""
    tab = load_cell_tables("i3_60ah")
    rng = np.random.default_rng(0)
    soc = rng.uniform(0.05, 0.95, 200)
    temp = rng.uniform(0.0, 30.0, 200)
    true = 0.1 + 0.05 * np.sin(3 * oa.KNOTS_SOC)       # smooth, so the curvature penalty barely biases it
    v = oa.pack_ocv_v(tab, soc, temp) + 96 * np.interp(soc, oa.KNOTS_SOC, true)
    pts = [oa.RestPoint(trip="S", time_s=0.0, rest_s=60.0, soc=s, temp_c=t, voltage_v=x, current_a=0.0)
           for s, t, x in zip(soc, temp, v, strict=True)]
    an = oa.fit_anchor(pts, tab)
    inner = (oa.KNOTS_SOC >= 0.1) & (oa.KNOTS_SOC <= 0.9)
    assert np.max(np.abs(an.delta_cell_v[inner] - true[inner])) < 2e-3
    assert an.rmse_before_v > 5.0 and an.rmse_after_v < 0.1


def test_anchor_needs_points():
    with pytest.raises(ValueError, match="rest points"):
        oa.fit_anchor([], load_cell_tables("i3_60ah"))


def test_shipped_anchored_set_rebuilds_from_its_shipped_files(tmp_path):
    """OCV refitted from the shipped rest points, R0/R1/C1 from the recorded RC factors: the same bytes."""
    out = oa.rebuild_from_shipped(tmp_path / "set")
    for name in ("ocv.csv", "rc.csv", "meta.json"):
        assert (out / name).read_text() == (SET_DIR / name).read_text(), name


def test_rc_anchor_recovers_known_factors_at_the_trip_temperature():
    """A trip at 10 degC (a knot) whose voltage is the cell model with R0 x1.3, R1 x2, tau1 x4: the fit returns
    those factors at 10 degC; the other knots carry no data and stay at 1."""
    from ev_gym.fitting import rc_anchor as ra

    tab = load_cell_tables("i3_60ah_tum")
    rng = np.random.default_rng(2)
    n = 3000
    current = np.repeat(rng.uniform(-80.0, 150.0, n // 30), 30)
    trip = SimpleNamespace(name="S", dt_s=1.0, battery_current_a=current, soc=np.linspace(0.8, 0.5, n),
                           battery_temp_c=np.full(n, 10.0), battery_voltage_v=np.zeros(n))
    a = ra._trip_arrays(trip, tab)
    trip.battery_voltage_v = ra.pack_voltage_v(a, 1.3, 2.0, 4.0)
    fit = ra.fit_rc_anchor([trip], tab)
    i = int(np.flatnonzero(fit.knots_temp_c == 10.0)[0])
    assert fit.f0[i] == pytest.approx(1.3, rel=0.02) and fit.f1[i] == pytest.approx(2.0, rel=0.02)
    assert fit.ft[i] == pytest.approx(4.0, rel=0.02) and fit.rmse_after_v < 0.01 < fit.rmse_before_v
    assert np.allclose([fit.f0[0], fit.f1[0], fit.ft[0]], 1.0, atol=1e-9)


def test_rc_anchor_factors_recorded_with_their_trips():
    import json

    rec = json.loads((SET_DIR / "meta.json").read_text())["rc_anchor"]
    assert not set(rec["trips"]) & set(oa.HOLDOUT) and len(rec["trips"]) >= 30
    assert rec["pack_voltage_rmse_v"]["after"] < rec["pack_voltage_rmse_v"]["before"]
    assert all(f >= 1.0 for f in rec["r0_factor"])   # the car's resistance is above the interim table's


def test_anchored_ocv_matches_held_out_rest_voltages_within_2v():
    """37 rest points of the held-out trips (never fitted): the interim OCV is 14 V off, the anchored <= 2 V
    RMSE (1.53 V measured; TripB26 at SOC 22 %, where the fit has ~1 point per knot, is the worst)."""
    held = oa.read_rest_points(SET_DIR / oa.REST_HOLDOUT_CSV)
    fit = oa.read_rest_points(SET_DIR / oa.REST_CSV)
    assert len(held) >= 30 and not {p.trip for p in held} & {p.trip for p in fit}
    assert not {p.trip for p in fit} & set(oa.HOLDOUT)
    assert oa.rest_rmse_v(held, load_cell_tables("i3_60ah")) > 10.0
    assert oa.rest_rmse_v(held, load_cell_tables("i3_60ah_tum")) <= 2.0
    assert oa.rest_rmse_v(fit, load_cell_tables("i3_60ah_tum")) <= 1.5


def test_stock_config_keeps_the_interim_table_set():
    from ev_gym.config import load_config

    assert load_config("i3_stock").battery.table_set == "i3_60ah"
