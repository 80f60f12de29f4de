"""Loader tests: TUM raw format, generic schema, validation/repair of bad data."""

from __future__ import annotations

import gzip

import numpy as np
import pandas as pd
import pytest
from shared_data import needs_shared, shared_path

from ev_gym.errors import DataError
from ev_gym.measured.columns import normalise_header
from ev_gym.measured.load import load_trip, shipped_trips, write_trip
from ev_gym.measured.resample import resample_mean
from ev_gym.measured.schema import read_schema, write_schema
from ev_gym.measured.tum import read_overview, read_tum_raw

TUM = ("data", "tum_bmw_i3")
SHARED = shared_path(*TUM)
TUM_HEADER = ["Time [s]", "Velocity [km/h]", "Elevation [m]", "Battery Voltage [V]", "Battery Current [A]",
              "Battery Temperature [°C]", "SoC [%]", "max. SoC [%)", "Heating Power CAN [kW]",
              "AirCon Power [kW]", "Ambient Temperature [°C] ", "Cabin Temperature Sensor [°C]"]


def _frame(n=600, dt=0.1):
    t = np.arange(n) * dt
    return pd.DataFrame({"time_s": t, "speed_mps": 10 + np.sin(t / 5), "battery_current_a": 30 + 0 * t,
                         "battery_voltage_v": 380 - 0.01 * t, "soc": 0.8 - 1e-5 * t,
                         "ambient_temp_c": 5 + 0 * t,
                         "elevation_m": 500 + 0.05 * t, "battery_temp_c": 10 + 0 * t,
                         "heater_power_w": 3000 + 0 * t})


def _write(tmp_path, df, name="T.csv"):
    return write_schema(df, tmp_path / name, {"name": "T", "source": "synthetic test"})


def _write_tum(path, rows, header=TUM_HEADER):
    text = "\r\n".join([";".join(header)] + [";".join(str(v) for v in r) for r in rows]) + "\r\n"
    with gzip.open(path, "wb") as fh:
        fh.write(text.encode("latin-1"))


def test_normalise_header_variants():
    assert normalise_header("Battery Temperature [°C] ") == "battery_temperature_degc"
    assert normalise_header("max. SoC [%)") == normalise_header("max. SoC [%]") == "max_soc_pct"
    assert normalise_header("Velocity [km/h]") == "velocity_kmh"


def test_tum_units_and_sign(tmp_path):
    rows = [[i / 10, 36.0, 500, 380.0, -50.0, 12, 80.0, 90, 2.5, 0.4, 3.5, 15] for i in range(30)]
    _write_tum(tmp_path / "TripX01.csv.gz", rows)
    d = read_tum_raw(tmp_path / "TripX01.csv.gz")
    assert d["speed_mps"].iloc[0] == pytest.approx(10.0)
    assert d["battery_current_a"].iloc[0] == pytest.approx(50.0)   # flipped: + discharge
    assert d["soc"].iloc[0] == pytest.approx(0.80)
    assert d["heater_power_w"].iloc[0] == pytest.approx(2500.0)
    assert d["aircon_power_w"].iloc[0] == pytest.approx(400.0)
    assert d["ambient_temp_c"].iloc[0] == pytest.approx(3.5)        # trailing-space header matched
    trip = load_trip(tmp_path / "TripX01.csv.gz")
    assert trip.n_steps == 3 and trip.battery_power_w[0] == pytest.approx(380 * 50)


def test_tum_missing_required_column(tmp_path):
    header = [h for h in TUM_HEADER if not h.startswith("Battery Current")]
    _write_tum(tmp_path / "TripX02.csv.gz", [[0] * len(header)] * 5, header)
    with pytest.raises(DataError, match="battery_current_a"):
        read_tum_raw(tmp_path / "TripX02.csv.gz")


@needs_shared(*TUM, "TripB22.csv.gz")
@needs_shared(*TUM, "overview.csv")
def test_real_tum_file_and_overview():
    d = read_tum_raw(SHARED / "TripB22.csv.gz")
    assert len(d) > 10000 and d["battery_current_a"].median() > 0   # mostly discharging
    ov = read_overview(SHARED / "overview.csv")
    assert ov.loc["TripB22", "extra_mass_kg"] == 80 and ov.loc["TripB09", "extra_mass_kg"] == 70
    assert ov.loc["TripB14", "extra_mass_kg"] == 70 and ov.loc["TripA01", "extra_mass_kg"] == 0
    trip = load_trip(SHARED / "TripB22.csv.gz")
    assert trip.meta.extra_mass_kg == 80 and trip.meta.season == "winter"
    assert any(r.column == "soc" for r in trip.repairs)   # last row has NaN SoC -> rebuilt, reported


def test_schema_roundtrip_and_unit_variants(tmp_path):
    df = _frame()
    back, meta = read_schema(_write(tmp_path, df))
    assert meta["name"] == "T" and np.allclose(back["speed_mps"], df["speed_mps"])
    alt = df.rename(columns={"speed_mps": "speed_kmh", "soc": "soc_pct", "heater_power_w": "heater_power_kw"})
    alt["speed_kmh"] *= 3.6
    alt["soc_pct"] *= 100
    alt["heater_power_kw"] /= 1000
    back2, _ = read_schema(_write(tmp_path, alt, "alt.csv.gz"))
    for c in ("speed_mps", "soc", "heater_power_w"):
        assert np.allclose(back2[c], df[c])


def test_parquet_roundtrip(tmp_path):
    pytest.importorskip("pyarrow")
    trip = load_trip(_write(tmp_path, _frame()))
    again = load_trip(write_trip(trip, tmp_path / "T.parquet"))
    assert np.allclose(again.speed_mps, trip.speed_mps) and again.name == "T"


def test_resample_mean_averages():
    df = _frame(n=100)
    out, n_empty = resample_mean(df, 1.0)
    assert n_empty == 0 and len(out) == 10
    assert out["speed_mps"].iloc[3] == pytest.approx(df["speed_mps"].iloc[30:40].mean())


def test_missing_column_error(tmp_path):
    with pytest.raises(DataError, match="soc"):
        load_trip(_write(tmp_path, _frame().drop(columns="soc")))


def test_short_nan_run_interpolated_and_reported(tmp_path):
    df = _frame()
    df.loc[100:109, "battery_voltage_v"] = np.nan
    trip = load_trip(_write(tmp_path, df))
    rep = [r for r in trip.repairs if r.column == "battery_voltage_v"]
    assert rep and rep[0].rows == ((100, 110),) and "interpolation" in rep[0].action
    assert np.all(np.isfinite(trip.battery_voltage_v))


def test_long_nan_run_required_is_error(tmp_path):
    df = _frame()
    df.loc[100:199, "speed_mps"] = np.nan
    with pytest.raises(DataError, match="speed_mps"):
        load_trip(_write(tmp_path, df))


def test_long_nan_run_optional_channel_dropped(tmp_path):
    df = _frame()
    df.loc[100:199, "heater_power_w"] = np.nan
    trip = load_trip(_write(tmp_path, df))
    assert trip.heater_power_w is None
    assert any(r.column == "heater_power_w" and "dropped" in r.action for r in trip.repairs)


def test_edge_nan_trimmed_and_reported(tmp_path):
    df = _frame()
    df.loc[590:, "speed_mps"] = np.nan   # speed cannot be rebuilt from the other channels (SOC can)
    trip = load_trip(_write(tmp_path, df))
    rep = [r for r in trip.repairs if "trimmed" in r.action]
    assert rep and rep[0].rows == ((590, 600),) and trip.n_steps == 59


def test_time_backwards_is_error(tmp_path):
    df = _frame()
    df.loc[300, "time_s"] = 10.0
    with pytest.raises(DataError, match="backwards"):
        load_trip(_write(tmp_path, df))


def test_duplicate_timestamps_removed_and_reported(tmp_path):
    df = _frame()
    df.loc[301, "time_s"] = df.loc[300, "time_s"]
    df = df.drop(index=302).reset_index(drop=True)
    trip = load_trip(_write(tmp_path, df))
    assert any(r.column == "time_s" and r.rows == ((301, 302),) for r in trip.repairs)


def test_large_gap_is_error_small_gap_reported(tmp_path):
    df = _frame(n=2000)
    with pytest.raises(DataError, match="gap"):
        load_trip(_write(tmp_path, df.drop(index=range(500, 600))))
    trip = load_trip(_write(tmp_path, df.drop(index=range(500, 520))))
    assert any("gap" in r.action for r in trip.repairs) and trip.n_steps == 200


def test_impossible_values(tmp_path):
    df = _frame()
    df.loc[50, "soc"] = 1.2
    with pytest.raises(DataError, match="SOC"):
        load_trip(_write(tmp_path, df))
    df = _frame()
    df.loc[50:52, "speed_mps"] = -3.0
    with pytest.raises(DataError, match="speed"):
        load_trip(_write(tmp_path, df))
    df = _frame()
    df.loc[50:52, "speed_mps"] = -0.1
    trip = load_trip(_write(tmp_path, df))
    assert any(r.column == "speed_mps" and r.rows == ((50, 53),) for r in trip.repairs)
    assert trip.speed_mps.min() >= 0


def test_shipped_subset_loads():
    names = shipped_trips()
    assert len(names) >= 20 and "TripB22" in names and "TripA22" in names
    trip = load_trip("TripB22")
    assert trip.dt_s == 1.0 and trip.meta.extra_mass_kg == 80 and trip.heater_power_w is not None
    assert "doi:10.21227/6jr9-5235" in trip.source
    w = trip.withhold(["heater", "aircon"])
    assert w.heater_power_w is None and w.aircon_power_w is None and w.withheld == ("aircon", "heater")
    assert np.isfinite(trip.grade_rad).all() and np.abs(trip.grade_rad).max() < 0.15


def test_trip_to_cycle():
    pytest.importorskip("ev_gym.cycles")
    c = load_trip("TripA22").to_cycle()
    assert c.speed_mps.size == c.time_s.size and c.dt_s == 1.0


def test_grade_source_accelerometer_or_elevation(tmp_path):
    trip = load_trip("TripA22")   # shipped trips carry the longitudinal accelerometer
    assert trip.grade_source == "accelerometer" and trip.grade_info["accel_corr"] > 0.9
    # bias removed so the integrated rise matches the net elevation change of the trip
    rise = np.sum(np.sin(0.5 * (trip.grade_rad[1:] + trip.grade_rad[:-1])) * np.diff(
        np.concatenate(([0.0], np.cumsum(0.5 * (trip.speed_mps[1:] + trip.speed_mps[:-1]))))))
    assert abs(rise - (trip.elevation_m[-1] - trip.elevation_m[0])) < 0.01   # m
    df = _frame()   # no accelerometer: elevation-based grade
    t2 = load_trip(_write(tmp_path, df))
    assert t2.grade_source == "elevation"
    # an accelerometer channel that does not track dv/dt is rejected with the reason
    df["accel_mps2"] = np.random.default_rng(0).normal(0.0, 1.0, len(df))
    t3 = load_trip(_write(tmp_path, df, "T3.csv"))
    assert t3.grade_source == "elevation" and "rejected" in t3.grade_info["fallback"]
    df = df.drop(columns=["elevation_m", "accel_mps2"])
    assert load_trip(_write(tmp_path, df, "T4.csv")).grade_source == "none"


def _noisy_frame(n=1200, dt=0.1, seed=0):
    df = _frame(n, dt)
    rng = np.random.default_rng(seed)
    df["battery_current_a"] = 30 + rng.normal(0, 2, n)      # a real current is never a straight line
    df["battery_voltage_v"] = 380 - 0.05 * df["battery_current_a"]
    return df


def _fill_straight(df, a, b):
    """Overwrite rows a..b (inclusive) of speed, current, voltage by straight lines between rows a and b."""
    for col in ("speed_mps", "battery_current_a", "battery_voltage_v"):
        df.loc[a:b, col] = np.linspace(df.loc[a, col], df.loc[b, col], b - a + 1)
    return df


def test_interpolated_segment_near_start_cut_and_reported(tmp_path):
    df = _fill_straight(_noisy_frame(n=2400), 100, 400)  # 30 s of linear fill after 10 s of data, 240 s in all
    trip = load_trip(_write(tmp_path, df))
    rep = [r for r in trip.repairs if "interpolated" in r.action]
    assert len(rep) == 1 and rep[0].rows == ((0, 401),) and "100-401" in rep[0].action
    assert trip.duration_s == pytest.approx(200.0)        # rows 401..2399 at 10 Hz (199.9 s) -> 200 bins of 1 s


def test_no_interpolated_segment_in_measured_noise(tmp_path):
    trip = load_trip(_write(tmp_path, _noisy_frame()))
    assert not [r for r in trip.repairs if "interpolated" in r.action]


def test_interpolated_segment_in_the_middle_is_error(tmp_path):
    df = _fill_straight(_noisy_frame(), 400, 800)        # cutting it would cost > 25 % of the 1200 rows
    with pytest.raises(DataError, match="interpolated"):
        load_trip(_write(tmp_path, df))


def test_shipped_tripb02_has_its_logger_dropout_cut():
    """TUM TripB02 rows 649-1992 (10 Hz): speed, current, voltage and the heater channel ramp linearly (the
    heater to a physically impossible 40 kW); the shipped 1 Hz file starts after it and says so."""
    trip = load_trip("TripB02")
    assert any("interpolated" in r.action for r in trip.repairs)
    assert trip.heater_power_w.max() < 7000.0             # the i3's HV heater saturates near 6 kW


@needs_shared(*TUM, "TripB02.csv.gz")
def test_full_tripb02_dropout_is_found_and_cut_at_row_1992():
    raw = load_trip(SHARED / "TripB02.csv.gz")
    assert [r.rows for r in raw.repairs if "interpolated" in r.action] == [((0, 1992),)]


def test_withhold_then_restore_round_trip():
    trip = load_trip("TripB25")
    held = trip.withhold(["heater", "aircon"])
    assert held.heater_power_w is None and np.array_equal(held.withheld_value("heater"), trip.heater_power_w)
    back = held.restore(["heater", "aircon"])
    assert back.withheld == () and np.array_equal(back.heater_power_w, trip.heater_power_w)
    assert np.array_equal(back.aircon_power_w, trip.aircon_power_w)
