"""The candidate climate logic (configs/i3_tum_climate.toml: i3_tum + a 1 K mild-weather band and a cabin start a
quarter of the way from the sensor's 10 degC floor down to the ambient, selected on the fit trips by
ev_gym.measured.studies.cabin_study) on the held-out shipped trips, as `ev-gym validate` runs it
(heater and A/C withheld, declared loads applied), against issue 24's bounds: cabin temperature RMSE <= 3 K,
model / measured heater energy 0.8-1.25 where the car heated (> 0.1 kWh) and <= 0.1 kWh where it did not, mean
SOC MAE <= 0.3 pp, every trip's energy error <= 8 % and the median <= 4 %. Where a bound is not reached the
test is a strict xfail naming the measured floor (docs/calibration.md section 11)."""

import numpy as np
import pytest

from ev_gym.measured.calibrated_model import load_model
from ev_gym.measured.fidelity import HOLDOUT, fidelity_table

HEATED_KWH = 0.1


@pytest.fixture(scope="module")
def rows():
    return {r.trip: r for r in fidelity_table(load_model("i3_tum_climate"))}


@pytest.fixture(scope="module")
def default_rows():
    return {r.trip: r for r in fidelity_table(load_model())}


def _heated(rows):
    return {n: r for n, r in rows.items() if r.measured_heater_energy_kwh > HEATED_KWH}


def _not_heated(rows):
    return {n: r for n, r in rows.items() if r.measured_heater_energy_kwh <= HEATED_KWH}


def test_the_band_stops_the_heating_where_the_car_did_not_heat(rows, default_rows):
    # A17 (set-point 25 degC at 15.8), A27, A29 (29 degC at 22.2): the default heats A17 and A29 above 0.1 kWh
    assert list(rows) == list(HOLDOUT)
    assert set(_not_heated(rows)) == {"TripA17", "TripA27", "TripA29"}
    assert max(r.model_heater_energy_kwh for r in _not_heated(default_rows).values()) > HEATED_KWH
    assert all(r.model_heater_energy_kwh <= HEATED_KWH for r in _not_heated(rows).values())


def test_the_candidate_keeps_the_winter_trips_off_the_sensor_floor_as_the_default_has_them(rows, default_rows):
    # every winter trip is below band_ambient_min_c (10 degC): the stock law; B25, B26, B35 start above the
    # sensor's floor, so their start is the default's too: the same numbers
    for name in ("TripB25", "TripB26", "TripB35"):
        assert rows[name] == default_rows[name]


def test_cabin_temperature_rmse_within_3k_on_every_held_out_trip_but_a27(rows, default_rows):
    assert all(r.cabin_temp_rmse_k <= 3.0 for n, r in rows.items() if n != "TripA27")
    assert default_rows["TripB30"].cabin_temp_rmse_k > 3.0   # the default's floor start: 3.9 K


@pytest.mark.xfail(strict=True, reason="floor: TripA27 4.3 K (the car's A/C stayed off for its first 13 min with the "
                   "cabin at 33 degC against a 25 degC set-point; nothing in the data says when it came on)")
def test_cabin_temperature_rmse_within_3k_on_every_held_out_trip(rows):
    assert all(r.cabin_temp_rmse_k <= 3.0 for r in rows.values())


def test_heater_energy_within_080_125_on_every_heated_winter_trip_but_b38(rows):
    heated = {n: r for n, r in _heated(rows).items() if n.startswith("TripB") and n != "TripB38"}
    assert len(heated) == 5
    assert all(0.8 <= r.heater_energy_ratio <= 1.25 for r in heated.values())


@pytest.mark.xfail(strict=True, reason="floor: TripA24 0.00 (its 0.17 kWh are heater bursts under A/C with the cabin "
                   "4-5 K above its set-point), TripA31 0.57 (bursts up to 7 kW with the cabin at or above its "
                   "set-point), TripB38 2.29 (sunny -0.9 degC morning: no irradiance in the data)")
def test_heater_energy_within_080_125_on_every_heated_held_out_trip(rows):
    assert all(0.8 <= r.heater_energy_ratio <= 1.25 for r in _heated(rows).values())


@pytest.mark.xfail(strict=True, reason="floor: mean 0.51 pp; TripB38 1.79 pp (its heater, above), the others "
                   "0.12-0.70 pp")
def test_mean_soc_mae_within_03pp(rows):
    assert np.mean([r.soc_mae_pp for r in rows.values()]) <= 0.3


@pytest.mark.xfail(strict=True, reason="floor: median 6.2 %; TripB38 +14.6 %, TripB26 +9.3 % (driving physics: +7.3 "
                   "% with the measured HVAC fed), TripA27 -9.2 %, TripA31 -8.8 % (summer trips under-predicted "
                   "once the model no longer heats them)")
def test_trip_energy_error_within_8pct_on_every_trip_and_median_within_4pct(rows):
    errors = [abs(r.energy_error_frac) for r in rows.values()]
    assert max(errors) <= 0.08 and np.median(errors) <= 0.04


def test_the_candidate_is_the_fit_trips_best_in_its_neighbourhood_of_the_study_grid():
    # ev_gym.measured.studies.cabin_study selected it on the FIT trips only; its neighbours on the grid score worse
    import dataclasses

    from ev_gym.config import load_config
    from ev_gym.measured.fidelity import FIT
    from ev_gym.measured.studies import cabin_study

    fit = cabin_study.load_withheld(FIT)
    candidate, default = load_config("i3_tum_climate").cabin, load_config("i3_tum").cabin
    best = cabin_study.penalty(cabin_study.cabin_rows(candidate, fit))
    assert best < cabin_study.penalty(cabin_study.cabin_rows(default, fit))
    for band in (0.5, 1.0, 1.5):
        for floor in (0.0, 0.25, 0.5):
            if (band, floor) != (candidate.setpoint_band_k, candidate.sensor_floor_start_frac):
                other = dataclasses.replace(candidate, setpoint_band_k=band, sensor_floor_start_frac=floor)
                assert cabin_study.penalty(cabin_study.cabin_rows(other, fit)) > best
