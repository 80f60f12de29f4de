"""Declared loads (trip notes such as '+70 kg') in replay and validate; mass-check's noise floor and the joint
fit of trips that share a load (issue 24 items 2, 4, 5)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from ev_gym.cli import main
from ev_gym.measured.calibrated_model import load_model
from ev_gym.measured.fidelity import fidelity_table
from ev_gym.measured.load import load_trip, shipped_trips
from ev_gym.measured.mass import excess_interval, mass_check, noise_floor
from ev_gym.measured.replay import replay

NOTED = "TripB25"     # '+70 kg', a held-out winter trip


def test_replay_carries_the_declared_load_as_the_extra_mass_effect_would():
    trip, model = load_trip(NOTED), load_model()
    assert trip.meta.extra_mass_kg == 70.0
    plain = replay(trip, model)
    loaded = replay(trip, model, declared_loads=True)
    same = replay(trip, model.with_effect("extra_mass", {"mass_kg": 70.0}))
    for ch in ("battery_power_w", "soc", "battery_voltage_v"):
        np.testing.assert_allclose(loaded.pred[ch], same.pred[ch], rtol=0, atol=1e-12)
    # 70 kg on ~1.4 t: more traction energy, not a different trip
    e_plain, e_loaded = plain.pred["battery_power_w"].sum(), loaded.pred["battery_power_w"].sum()
    assert 1.002 < e_loaded / e_plain < 1.05


def test_a_trip_without_a_note_replays_the_same_with_or_without_declared_loads():
    trip, model = load_trip("TripB26"), load_model()
    assert trip.meta.extra_mass_kg == 0.0
    np.testing.assert_array_equal(replay(trip, model).pred["battery_power_w"],
                                  replay(trip, model, declared_loads=True).pred["battery_power_w"])


def test_validate_applies_the_declared_load_unless_told_not_to(capsys):
    model = load_model()
    with_load, = fidelity_table(model, [NOTED])
    without, = fidelity_table(model, [NOTED], declared_loads=False)
    assert with_load.energy_error_frac > without.energy_error_frac + 0.002
    assert main(["validate", "--trips", NOTED, "--no-declared-loads"]) == 0
    assert f"{without.energy_error_frac:+.3f}" in capsys.readouterr().out


def test_replay_command_says_the_declared_load_is_applied(capsys):
    assert main(["replay", NOTED]) == 0
    assert "declared extra load +70 kg" in capsys.readouterr().out


def test_excess_interval_hand_computed():
    floor = noise_floor(np.array([-10.0, 10.0, 30.0]))      # mean 10, SD 20
    assert floor == {"n": 3, "baseline_kg": 10.0, "floor_kg": 20.0,
                     "source": "the 3 trips of this check without a declared load"}
    r = excess_interval(110.0, 15.0, floor, 2)
    se = np.sqrt(15.0**2 + 20.0**2 * (1 / 2 + 1 / 3))        # 23.45 kg
    half = stats.t.ppf(0.975, 2) * se                          # t(2) = 4.303
    assert r["excess_kg"] == 100.0 and r["se_kg"] == pytest.approx(se, rel=1e-12)
    assert r["interval_kg"] == pytest.approx([100.0 - half, 100.0 + half], rel=1e-12)
    assert excess_interval(1.0, 1.0, noise_floor(np.array([3.0])), 1)["interval_kg"] is None


def test_mass_check_group_must_name_its_trips(capsys):
    assert main(["mass-check", "TripB22", "TripB23", "--group", "TripB22,TripB99"]) != 0
    assert "--group 'TripB22,TripB99': ['TripB99'] not among the trips" in capsys.readouterr().err


def test_joint_estimate_of_the_declared_passengers_holds_the_declared_mean():
    """The four shipped trips noted '+60 kg' .. '+80 kg' (B22-B25) fitted jointly on the shipped default, over
    the baseline of the 21 shipped trips without a note: the 95 % interval (block SE and the measured noise
    floor) holds their declared mean (67.5 kg) and excludes 0. The single-trip Jacobian SEs (median 14 kg)
    are 4x below the measured floor (SD 53 kg): a floor-free interval would not hold."""
    trips = [load_trip(n) for n in shipped_trips()]
    noted = tuple(t.name for t in trips if t.meta.extra_mass_kg > 0)
    assert noted == ("TripB22", "TripB23", "TripB24", "TripB25")
    res = mass_check(trips, load_model(), groups=[noted])
    fl = res["noise_floor"]
    assert fl["n"] == 21 and 30.0 < fl["floor_kg"] < 80.0
    assert fl["floor_kg"] > 2.0 * np.median([r["stderr_kg"] for r in res["trips"] if r["declared_kg"] == 0])
    g, = res["groups"]
    lo, hi = g["interval_kg"]
    assert g["declared_mean_kg"] == pytest.approx(67.5)
    assert 0.0 < lo <= g["declared_mean_kg"] <= hi
    # each un-noted trip's own interval holds 0 but for at most one in twenty (the floor is measured on them)
    misses = [r["trip"] for r in res["trips"]
              if r["declared_kg"] == 0 and not r["interval_kg"][0] <= 0.0 <= r["interval_kg"][1]]
    assert len(misses) <= 2, misses


def test_mass_check_on_a_few_trips_takes_the_shipped_floor_and_says_so(capsys):
    """Two trips without a declared load give a floor of 1 degree of freedom (intervals of +-300 kg); on the
    shipped default with every channel fed, mass-check takes the floor the coverage study measured on 11 trips
    instead: interval t(10) * sqrt(se_block^2 + floor^2 (1 + 1/11)) around the fit minus that floor's baseline."""
    from ev_gym.measured.mass import shipped_floor
    from ev_gym.measured.uncertainty import load_floors

    base = load_model()
    fl = shipped_floor(base)
    raw = load_floors()["floors"]["extra_mass"]
    assert fl["n"] == 11 and fl["floor_kg"] == pytest.approx(np.sqrt(raw["cov_raw"][0][0]), rel=1e-12)
    assert shipped_floor(load_model("i3_tum_climate")) is None          # measured on another model: not used
    trips = [load_trip(n) for n in ("TripA02", "TripA04", "TripB23")]
    res = mass_check(trips, base, fallback=fl)
    assert res["noise_floor"]["source"].startswith("the shipped floor: 11 trips")
    r = res["trips"][2]
    half = stats.t.ppf(0.975, 10) * np.sqrt(r["stderr_block_kg"] ** 2 + fl["floor_kg"] ** 2 * (1 + 1 / 11))
    assert r["excess_kg"] == pytest.approx(r["fitted_kg"] - fl["baseline_kg"], rel=1e-12)
    assert r["half_width_kg"] == pytest.approx(half, rel=1e-12)
    assert r["interval_kg"][0] <= r["declared_kg"] <= r["interval_kg"][1]     # B23: '+60 kg'
    # the command: shipped floor with every channel fed, the given trips' own floor with a channel withheld
    assert main(["mass-check", "TripA02", "TripA04", "TripB23"]) == 0
    assert "forced fits on the shipped floor: 11 trips of i3_tum" in capsys.readouterr().out
    assert main(["mass-check", "TripA02", "TripA04", "TripB23", "--withhold", "heater"]) == 0
    assert "forced fits on the 2 trips of this check without a declared load" in capsys.readouterr().out
