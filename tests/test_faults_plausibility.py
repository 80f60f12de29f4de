"""Silent nonsense becomes a flag: implausible measured trips, trip sets and simulate inputs are errors
(or reported warnings) naming the file, the channel and the evidence."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ev_gym.cycles import Cycle, load
from ev_gym.errors import ConfigError, DataError
from ev_gym.measured.load import load_trip, shipped_trips
from ev_gym.measured.plausibility import check_distinct, check_holdout_disjoint
from ev_gym.measured.schema import write_schema
from ev_gym.simulate import simulate


def _write(tmp_path, df: pd.DataFrame, name="drive.csv"):
    return write_schema(df, tmp_path / name, {"name": Path(name).stem, "source": "test"})


def _real(name="TripB22") -> pd.DataFrame:
    return load_trip(name).to_frame()


def test_no_shipped_trip_raises_a_flag():
    assert all(load_trip(n).warnings == () for n in shipped_trips())


@pytest.mark.parametrize("name", ["TripA22", "TripB22", "TripB38"])
def test_current_sign_inconsistent_with_the_soc_drop_is_an_error(tmp_path, name):
    df = _real(name)
    df["battery_current_a"] *= -1.0      # a charge-positive file declared discharge-positive
    with pytest.raises(DataError, match=r"sign inconsistent.*SOC falls.*drive\.csv.*battery_current_a"):
        load_trip(_write(tmp_path, df))


def test_soc_fraction_in_a_percent_column_is_an_error(tmp_path):
    df = _real().rename(columns={"soc": "soc_pct"})      # still 0..1
    with pytest.raises(DataError, match=r"percent column holds fractions.*column 'soc_pct'"):
        load_trip(_write(tmp_path, df))


def test_constant_soc_is_a_reported_warning(tmp_path):
    df = _real()
    df["soc"] = 0.8
    trip = load_trip(_write(tmp_path, df))
    assert len(trip.warnings) == 1 and "'soc'" in trip.warnings[0] and "constant SOC 0.800" in trip.warnings[0]
    assert "drive.csv" in trip.warnings[0]


@pytest.mark.parametrize("name", ["TripA02", "TripB17", "TripA09"])
def test_kmh_in_an_mps_column_is_an_error(tmp_path, name):
    df = _real(name)       # A09 (15.6 m/s top) stays below the speed limit: the accelerometer catches it
    df["speed_mps"] *= 3.6
    with pytest.raises(DataError, match=r"km/h in an m/s column.*drive\.csv.*column 'speed_mps'"):
        load_trip(_write(tmp_path, df))


def test_mps_in_a_kmh_column_is_an_error_by_the_accelerometer(tmp_path):
    df = _real("TripA22").rename(columns={"speed_mps": "speed_kmh"})   # m/s values, read as km/h
    with pytest.raises(DataError, match="m/s in a km/h column"):
        load_trip(_write(tmp_path, df))


def test_kmh_in_an_mps_column_without_accelerometer_is_caught_by_speed_or_acceleration(tmp_path):
    df = _real("TripB17").drop(columns="accel_mps2")
    df["speed_mps"] *= 3.6                          # 149 m/s top
    with pytest.raises(DataError, match=r"speed 149\.\d m/s .* implausible"):
        load_trip(_write(tmp_path, df))
    df = _real("TripA09").drop(columns="accel_mps2")  # urban, 15.6 m/s top: 56 "m/s" passes the speed limit
    df["speed_mps"] *= 3.6
    trip = load_trip(_write(tmp_path, df))
    assert any("tyre grip" in w and "'speed_mps'" in w for w in trip.warnings)


def test_all_zero_current_is_an_error(tmp_path):
    df = _real()
    df["battery_current_a"] = 0.0
    with pytest.raises(DataError, match=r"zero in every row.*battery_current_a"):
        load_trip(_write(tmp_path, df))


def test_standstill_only_trip_is_a_reported_warning(tmp_path):
    t = np.arange(0, 600.0, 1.0)
    df = pd.DataFrame({"time_s": t, "speed_mps": 0 * t, "battery_current_a": 8.0 + 0 * t,
                       "battery_voltage_v": 370.0 + 0 * t, "soc": 0.8 - 8 * t / 3600 / 60,
                       "ambient_temp_c": -5 + 0 * t})
    trip = load_trip(_write(tmp_path, df, "parked.csv"))
    assert any("standstill only" in w and "'speed_mps'" in w and "parked.csv" in w for w in trip.warnings)


@pytest.mark.parametrize("factor", [0.1, 0.5])
def test_current_voltage_energy_far_from_the_soc_energy_is_a_reported_warning(tmp_path, factor):
    # (a current scaled up, e.g. 3x, exceeds the pack's current limits: an error, tests/test_channel_ranges.py)
    df = _real("TripB23")
    df["battery_current_a"] *= factor             # e.g. current logged in 10 A units, or half the channels
    trip = load_trip(_write(tmp_path, df))
    hit = [w for w in trip.warnings if "x the SOC energy" in w]
    assert hit and "drive.csv" in hit[0]
    ratio = float(hit[0].split(" kWh is ")[1].split(" x ")[0])
    assert factor * 0.95 < ratio < factor * 1.1          # the trip's own capacity is 61.7 Ah, nominal 60


def test_the_same_trip_twice_by_name_or_content_is_an_error(tmp_path):
    a = load_trip("TripA17")
    with pytest.raises(ConfigError, match="given twice"):
        check_distinct([a, load_trip("TripA17")], ["TripA17", "TripA17"])
    renamed = dataclasses.replace(a, name="MyDrive")
    with pytest.raises(ConfigError, match="same data"):
        check_distinct([a, renamed], ["TripA17", "my.csv"])
    check_distinct([a, load_trip("TripA24")])       # different trips pass


def test_a_trip_in_both_fit_set_and_holdout_is_an_error():
    a, b = load_trip("TripA17"), load_trip("TripA24")
    with pytest.raises(ConfigError, match="also in the fit set"):
        check_holdout_disjoint([a, b], [load_trip("TripA17")])
    with pytest.raises(ConfigError, match="same data as fit trip 'TripA24'"):
        check_holdout_disjoint([a, b], [dataclasses.replace(b, name="Copy")])
    check_holdout_disjoint([a], [b])


def _sim(cycle="udds", **kw):
    return simulate(cycle, ambient_temp_c=kw.pop("ambient_temp_c", 20.0), initial_soc=0.9, trace=False, **kw)


def test_a_cycle_step_beyond_the_driver_models_range_is_an_error():
    udds = load("udds")
    with pytest.raises(ConfigError, match="time step 100 s is above the 10 s"):
        _sim(udds.resample(100.0))
    assert _sim(udds.resample(10.0)).summary["distance_km"] > 0      # the limit itself runs


def test_a_speed_trace_in_kmh_gets_a_note_naming_the_top_speed():
    udds = load("udds")
    res = _sim(dataclasses.replace(udds, speed_mps=udds.speed_mps * 3.6, name="udds_kmh"))
    assert any("above the vehicle's top speed" in n and "km/h" in n for n in res.summary["notes"])
    assert res.summary["trace_error_frac"] > 0.1                     # the nonsense the note explains
    assert _sim(udds).summary["notes"] == []


def test_impossible_grade_is_an_error_and_a_steeper_than_any_road_grade_a_note():
    udds = load("udds")
    with pytest.raises(ConfigError, match="not a road"):
        _sim(dataclasses.replace(udds, grade_rad=np.full_like(udds.time_s, 2.0)))
    steep = dataclasses.replace(udds, grade_rad=np.full_like(udds.time_s, math.atan(0.5)))
    res = simulate(steep, ambient_temp_c=20.0, initial_soc=0.9, trace=False, out_of_range="clamp")
    assert any("grade 50 %" in n and "steeper than any public road" in n for n in res.summary["notes"])


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"wind_speed_mps": float("nan")}, "wind_speed_mps"), ({"wind_speed_mps": 1e6}, "wind_speed_mps"),
    ({"wind_speed_mps": -float("inf")}, "wind_speed_mps"), ({"pressure_pa": 0.0}, "pressure_pa"),
    ({"pressure_pa": 101.325}, "not kPa"), ({"pressure_pa": float("nan")}, "pressure_pa"),
    ({"initial_battery_temp_c": float("nan")}, "initial_battery_temp_c"),
])
def test_impossible_environment_is_an_error(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        _sim(**kwargs)


def test_a_strong_but_possible_wind_and_high_altitude_run():
    s = _sim(wind_speed_mps=-15.0, pressure_pa=70e3).summary
    assert s["notes"] == [] and s["wh_per_km"] > 0


def test_cycle_with_grade_at_plus_90_degrees_cannot_be_built_silently():
    t = np.arange(10.0)
    cyc = Cycle(name="wall", time_s=t, speed_mps=np.full(10, 5.0), grade_rad=np.full(10, math.pi / 2),
                source="test")
    with pytest.raises(ConfigError, match="not a road"):
        _sim(cyc)


def test_a_trace_the_powertrain_cannot_follow_gets_a_note_after_the_run():
    t = np.arange(0.0, 30.0)
    v = np.minimum(7.0 * t, 42.0)          # 0 -> 151 km/h in 6 s: below grip and top speed, beyond 125 kW
    res = _sim(Cycle(name="launch", time_s=t, speed_mps=v, grade_rad=0 * t, source="test"))
    notes = [n for n in res.summary["notes"] if "missed the speed trace" in n]
    assert notes and res.summary["trace_error_frac"] > 0.05
    assert not any("top speed" in n or "tyre grip" in n for n in res.summary["notes"])


@pytest.mark.parametrize("temp_c", [-20.0, 25.0])
def test_no_shipped_cycle_gets_a_note(temp_c):
    from ev_gym.cycles import available

    for name in available():
        soc = 0.7 if name == "munich_urban" else 0.9
        s = simulate(name, ambient_temp_c=temp_c, initial_soc=soc, trace=False).summary
        assert s["notes"] == [], (name, s["notes"])


def test_replay_prints_the_warnings_and_the_repairs(tmp_path, capsys):
    from ev_gym.cli import main

    df = _real("TripA24")
    df["soc"] = 0.75
    df.loc[10:20, "battery_temp_c"] = np.nan
    assert main(["replay", str(_write(tmp_path, df))]) == 0
    out = capsys.readouterr().out
    assert "warning:" in out and "constant SOC 0.750" in out
    assert "repair: battery_temp_c rows [(10, 21)]" in out


def test_withholding_an_unknown_channel_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown channel 'cabin'"):
        load_trip("TripA24", withhold=["heater", "cabin"])
