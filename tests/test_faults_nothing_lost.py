"""Nothing lost: a channel missing for part of a trip is rebuilt from the other channels (and reported with
its rows); a trip is refused only when what remains cannot be replayed, the error naming the channel."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ev_gym.errors import DataError
from ev_gym.measured.load import load_trip, write_trip
from ev_gym.measured.schema import write_schema

B28 = Path(__file__).parent / "data" / "TripB28_unrepaired.csv.gz"
SOC_RESOLUTION = 0.001   # the TUM SoC channel is logged in 0.1 % steps


def _frame(n=600, dt=0.1, current_a=30.0):
    t = np.arange(n) * dt
    return pd.DataFrame({"time_s": t, "speed_mps": 10 + np.sin(t / 5), "battery_current_a": current_a + 0 * t,
                         "battery_voltage_v": 380 - 0.01 * t, "soc": 0.8 - current_a * t / 3600 / 60,
                         "ambient_temp_c": 5 + 0.001 * t, "heater_power_w": 3000 + 0 * t})


def _write(tmp_path, df, name="T.csv"):
    return write_schema(df, tmp_path / name, {"name": "T", "source": "synthetic test"})


def _masked(tmp_path, name, rows: slice, column="soc"):
    """A shipped trip written back with `column` removed over `rows` (1 Hz rows)."""
    trip = load_trip(name)
    df = trip.to_frame()
    measured = df[column].to_numpy().copy()
    df.loc[df.index[rows], column] = np.nan
    path = write_schema(df, tmp_path / f"{name}.csv", {"name": name, "source": "masked"})
    return load_trip(path), measured


def test_real_trip_with_soc_missing_for_its_last_12_percent_is_loaded_whole():
    trip = load_trip(B28)
    assert trip.n_steps == 1367                                  # not trimmed to the 1204 rows with SoC
    rep = [r for r in trip.repairs if r.column == "soc"]
    assert len(rep) == 1 and rep[0].rows == ((1204, 1367),) and "coulomb counting" in rep[0].action
    # by hand: the rebuilt SoC falls by the integrated current over the capacity quoted in the repair
    cap_ah = float(rep[0].action.split("capacity ")[1].split(" Ah")[0])
    q_ah = np.sum(0.5 * (trip.battery_current_a[1204:] + trip.battery_current_a[1203:-1])) / 3600
    assert trip.soc[-1] == pytest.approx(trip.soc[1203] - q_ah / cap_ah, abs=2e-4)
    assert 55 < cap_ah < 68                                      # a 60 Ah pack


@pytest.mark.parametrize("name", ["TripA22", "TripB22", "TripB38", "TripA02"])
def test_soc_present_for_only_the_first_40_percent_is_rebuilt_within_the_logging_resolution(tmp_path, name):
    n = load_trip(name).n_steps
    trip, measured = _masked(tmp_path, name, slice(int(0.4 * n), None))
    assert trip.n_steps == n
    assert np.abs(trip.soc - measured).max() < 1.5 * SOC_RESOLUTION
    assert any(r.column == "soc" and r.rows == ((int(0.4 * n), n),) for r in trip.repairs)


def test_interior_soc_gap_meets_the_measured_soc_on_both_sides(tmp_path):
    n = load_trip("TripB25").n_steps
    a, b = n // 4, 3 * n // 4
    trip, measured = _masked(tmp_path, "TripB25", slice(a, b))
    assert trip.soc[a - 1] == measured[a - 1] and trip.soc[b] == measured[b]
    assert np.abs(trip.soc - measured).max() < 1.5 * SOC_RESOLUTION


def test_leading_soc_gap_is_counted_back_from_the_first_measured_value(tmp_path):
    n = load_trip("TripB31").n_steps
    trip, measured = _masked(tmp_path, "TripB31", slice(0, n // 2))
    assert trip.n_steps == n and np.abs(trip.soc - measured).max() < 1.5 * SOC_RESOLUTION


def test_small_soc_span_uses_the_nominal_capacity_by_hand(tmp_path):
    df = _frame()                       # 30 A for 60 s: SoC falls 0.83 %, too little to fit a capacity
    df.loc[300:, "soc"] = np.nan
    trip = load_trip(_write(tmp_path, df))
    rep = [r for r in trip.repairs if r.column == "soc"]
    assert "60.0 Ah, nominal" in rep[0].action and rep[0].rows == ((300, 600),)
    expected = 0.8 - 30 * trip.time_s / 3600 / 60          # 1 s means of the 10 Hz ramp, same slope
    assert np.abs(trip.soc - (expected - 30 * 0.45 / 3600 / 60)).max() < 1e-6


def test_soc_missing_everywhere_is_refused_naming_soc(tmp_path):
    df = _frame()
    df["soc"] = np.nan
    with pytest.raises(DataError, match="'soc'"):
        load_trip(_write(tmp_path, df))


def test_long_gap_in_a_channel_that_cannot_be_rebuilt_names_it(tmp_path):
    for col in ("speed_mps", "battery_current_a", "battery_voltage_v"):
        df = _frame()
        df.loc[200:299, col] = np.nan
        with pytest.raises(DataError, match=col):
            load_trip(_write(tmp_path, df))
        df = _frame()
        df.loc[300:, col] = np.nan      # half the trip at the end: too much to trim
        with pytest.raises(DataError, match=f"{col}.*cannot be replayed|cannot be replayed.*{col}"):
            load_trip(_write(tmp_path, df))


def test_heater_power_is_rebuilt_from_heater_voltage_and_current(tmp_path):
    n = load_trip("TripB22").n_steps
    trip, measured = _masked(tmp_path, "TripB22", slice(n // 3, 2 * n // 3), column="heater_power_w")
    assert trip.heater_power_w is not None                        # not dropped
    rep = [r for r in trip.repairs if r.column == "heater_power_w"]
    assert rep and "heater_voltage_v x heater_current_a" in rep[0].action
    seg = slice(n // 3, 2 * n // 3)
    assert trip.heater_power_w[seg].mean() == pytest.approx(measured[seg].mean(), rel=0.02)


def test_long_ambient_temperature_gap_is_interpolated_and_reported(tmp_path):
    df = _frame()
    df.loc[100:399, "ambient_temp_c"] = np.nan
    trip = load_trip(_write(tmp_path, df))
    assert np.allclose(trip.ambient_temp_c, 5 + 0.001 * (trip.time_s + 0.45), atol=1e-6)
    assert any(r.column == "ambient_temp_c" and r.rows == ((100, 400),) for r in trip.repairs)


def test_battery_temperature_gap_is_interpolated_not_dropped(tmp_path):
    n = load_trip("TripB23").n_steps
    trip, measured = _masked(tmp_path, "TripB23", slice(300, 600), column="battery_temp_c")   # 5 minutes
    assert trip.battery_temp_c is not None
    assert np.abs(trip.battery_temp_c - measured).max() < 1.0                 # K: it changes slowly
    assert any(r.column == "battery_temp_c" and r.rows == ((300, 600),) for r in trip.repairs)
    assert trip.n_steps == n


def test_temperature_gaps_beyond_the_limit_drop_the_optional_channel_and_refuse_ambient(tmp_path):
    from ev_gym.measured.repairs import Limits

    df = _frame()
    df["battery_temp_c"] = 10.0
    df.loc[100:399, ["battery_temp_c", "ambient_temp_c"]] = np.nan
    path = _write(tmp_path, df)
    with pytest.raises(DataError, match=r"ambient temperature missing for more than 10 s.*'ambient_temp_c'"):
        load_trip(path, limits=Limits(max_slow_gap_s=10.0))
    df.loc[100:399, "ambient_temp_c"] = 5.0
    trip = load_trip(_write(tmp_path, df), limits=Limits(max_slow_gap_s=10.0))
    assert trip.battery_temp_c is None
    assert any(r.column == "battery_temp_c" and "dropped" in r.action for r in trip.repairs)


def test_rebuilt_trip_round_trips_with_its_repairs(tmp_path):
    trip = load_trip(B28)
    back = load_trip(write_trip(trip, tmp_path / "B28.csv.gz"))
    assert back.n_steps == trip.n_steps and np.allclose(back.soc, trip.soc, atol=1e-6)
    assert any(r.column == "soc" and "coulomb" in r.action for r in back.repairs)


# --- outputs: checked before any work, all of a run's files or none, strict JSON -------------------------

def _strict_load(path):
    import json

    def no_constant(name):
        raise ValueError(f"non-strict JSON constant {name}")

    return json.loads(Path(path).read_text(), parse_constant=no_constant)


def test_bad_output_paths_fail_before_any_simulation(tmp_path, monkeypatch, capsys):
    import importlib

    from ev_gym.cli import main

    def never(*args, **kwargs):
        raise AssertionError("simulate ran before the output paths were checked")

    monkeypatch.setattr(importlib.import_module("ev_gym.simulate"), "simulate", never)
    (tmp_path / "adir").mkdir()
    for argv in (["--out", str(tmp_path / "nodir" / "t.csv")], ["--plot", str(tmp_path / "adir")],
                 ["--out", str(tmp_path / "same.csv"), "--plot", str(tmp_path / "same.csv")]):
        assert main(["simulate", *argv]) == 2
        assert "error: --" in capsys.readouterr().err


def test_loop_checks_report_and_plots_before_loading_trips(tmp_path, monkeypatch, capsys):
    import ev_gym.measured.load
    from ev_gym.cli import main

    def never(*args, **kwargs):
        raise AssertionError("a trip was loaded before the outputs were checked")

    monkeypatch.setattr(ev_gym.measured.load, "load_trip", never)
    (tmp_path / "r.md").mkdir()                       # the Markdown beside the report cannot be written
    assert main(["loop", "TripA02", "--report", str(tmp_path / "r.json")]) == 2
    assert "r.md" in capsys.readouterr().err
    (tmp_path / "plots").write_text("a file")
    assert main(["loop", "TripA02", "--report", str(tmp_path / "x.json"), "--plots", str(tmp_path / "plots")]) == 2


def test_simulate_writes_trace_and_figure_together_or_neither(tmp_path, monkeypatch):
    import ev_gym.plots
    from ev_gym.cli import main

    out, fig = tmp_path / "trace.csv", tmp_path / "fig.png"
    out.write_text("old trace\n")

    def broken_plot(trace, path, **kwargs):
        Path(path).write_bytes(b"half a png")
        raise RuntimeError("disk full while plotting")

    monkeypatch.setattr(ev_gym.plots, "plot_run", broken_plot)
    with pytest.raises(RuntimeError, match="disk full"):
        main(["simulate", "--cycle", "udds", "--out", str(out), "--plot", str(fig)])
    assert out.read_text() == "old trace\n" and not fig.exists()          # the old file kept, no half files
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trace.csv"]    # temporaries removed


def test_simulate_json_is_strict_when_a_value_is_not_finite(tmp_path, capsys):
    import json

    from ev_gym.cli import main

    cyc = tmp_path / "parked.csv"
    cyc.write_text("time_s,speed_mps\n" + "".join(f"{t},0\n" for t in range(30)))
    assert main(["simulate", "--cycle", str(cyc), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"bare {c} in JSON"))
    assert summary["distance_km"] == 0 and summary["wh_per_km"] is None           # NaN -> null


def test_mass_check_report_is_strict_json(tmp_path):
    from ev_gym.cli import main

    report = tmp_path / "mass.json"
    assert main(["mass-check", "TripA17", "TripA24", "--report", str(report)]) == 0
    res = _strict_load(report)
    assert res["difference"] is None and [r["trip"] for r in res["trips"]] == ["TripA17", "TripA24"]
