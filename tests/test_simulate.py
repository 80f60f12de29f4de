"""Whole-model tests: energy conservation, trace following, limits, regen rule, thermal modes."""

import dataclasses

import numpy as np
import pytest

from ev_gym import cycles, simulate
from ev_gym.config import load_config
from ev_gym.cycles import Cycle
from ev_gym.model.params import GRAVITY_MPS2
from ev_gym.model.vehicle import air_density_kgpm3

STOCK = load_config("i3_stock")


@pytest.mark.parametrize("name", cycles.available())
@pytest.mark.parametrize("temp_c", [25.0, -20.0])
def test_energy_is_conserved_on_every_shipped_cycle(name, temp_c):
    r = simulate(name, STOCK, ambient_temp_c=temp_c, initial_soc=0.95, aux_power_w=300.0)   # hand checks: STOCK
    s, tr = r.summary, r.trace
    dt = float(np.median(np.diff(r.time_s)))
    terms = sum(s["energy_breakdown_kwh"].values())
    assert s["battery_energy_kwh"] == pytest.approx(terms, rel=5e-3)
    # independent checks of the named terms, recomputed from the speed trace
    cyc = cycles.load(name)
    v = np.concatenate(([cyc.speed_mps[0]], tr["speed_mps"].to_numpy()))
    e_m = STOCK.vehicle.inertia_factor * STOCK.vehicle.mass_kg
    kinetic_kwh = 0.5 * e_m * (v[-1] ** 2 - v[0] ** 2) / 3.6e6
    assert s["energy_breakdown_kwh"]["inertia"] == pytest.approx(kinetic_kwh, abs=1e-6)
    v_mean = 0.5 * (v[1:] + v[:-1])
    rho = air_density_kgpm3(temp_c + 273.15, 101325.0)
    aero_kwh = np.sum(0.5 * rho * 0.29 * 2.38 * v_mean**3) * dt / 3.6e6
    assert s["energy_breakdown_kwh"]["aero"] == pytest.approx(aero_kwh, rel=1e-9)
    assert s["energy_breakdown_kwh"]["aux"] == pytest.approx(300.0 * s["duration_s"] / 3.6e6, rel=1e-6)
    # coulomb counting: SOC drop = charge out / capacity
    charge_as = tr["battery_current_a"].sum() * dt
    assert 0.95 - s["final_soc"] == pytest.approx(charge_as / (60.0 * 3600.0), rel=1e-9)
    # chemical energy = terminal energy + battery losses
    assert s["battery_energy_kwh"] == pytest.approx(
        s["battery_terminal_energy_kwh"] + s["energy_breakdown_kwh"]["battery_loss"], rel=1e-9)


@pytest.mark.parametrize("name", ["udds", "hwfet", "us06"])
def test_trace_is_followed_within_2_percent_at_25c(name):
    s = simulate(name, ambient_temp_c=25.0, initial_soc=0.9).summary
    # metric: integral of |v_target - v| over the integral of v_target (distance-normalised)
    assert s["trace_error_frac"] < 0.02
    assert s["speed_max_abs_error_kmh"] < 3.2  # within the 2 mph dynamometer tolerance
    assert abs(s["distance_km"] - cycles.load(name).distance_m / 1000) / s["distance_km"] < 0.02


def test_cold_limits_peak_power_and_the_limiter_is_recorded():
    # the study's isothermal pack at ambient (i3_tum's lumped pack warms during US06 and its cabin heater adds
    # 5.5 kW to the battery power in the cold)
    warm = simulate("us06", STOCK, ambient_temp_c=25.0, initial_soc=0.9).summary
    cold = simulate("us06", STOCK, ambient_temp_c=-20.0, initial_soc=0.9)
    s = cold.summary
    assert s["limiter_discharge_steps"] > 10
    assert s["max_battery_power_kw"] < 0.8 * warm["max_battery_power_kw"]
    tr = cold.trace
    active = tr["limiter_state"] > 0.5
    # where the limiter acts, the battery delivers no more than the limit (small PI tolerance)
    assert (tr.loc[active, "battery_power_w"] <= tr.loc[active, "limit_discharge_w"] * 1.02 + 500).all()
    v_min = 96 * STOCK.battery.cell_voltage_min_v
    assert tr["battery_voltage_v"].min() > v_min - 5.0


@pytest.mark.parametrize("temp_c", [25.0, -20.0])
def test_motor_and_battery_stay_within_limits(temp_c):
    tr = simulate("us06", ambient_temp_c=temp_c, initial_soc=0.95).trace
    m = STOCK.motor
    assert tr["motor_torque_nm"].abs().max() <= m.torque_max_nm + 1e-6
    assert (tr["motor_torque_nm"] * tr["motor_speed_radps"]).max() <= m.power_peak_w * 1.03
    regen_mech = -(tr["motor_torque_nm"] * tr["motor_speed_radps"]).clip(upper=0)
    assert regen_mech.max() <= m.regen_power_max_w * 1.03
    assert tr["battery_current_a"].max() <= STOCK.battery.cell_current_max_discharge_a + 1e-6
    assert tr["battery_current_a"].min() >= -STOCK.battery.cell_current_max_charge_a - 1e-6
    assert tr["motor_speed_radps"].max() <= m.speed_max_radps


def _decel_cycle(v0_kmh: float, decel_mps2: float) -> Cycle:
    v0 = v0_kmh / 3.6
    n = int(v0 / decel_mps2) + 6
    t = np.arange(n, dtype=float)
    speed = np.concatenate(([v0] * 3, np.maximum(v0 - decel_mps2 * np.arange(1, n - 2), 0.0)))
    return Cycle(name="decel", time_s=t, speed_mps=speed, grade_rad=np.zeros(n), source="test")


def test_regen_rule_friction_only_when_regen_falls_short_by_more_than_10_nm():
    gentle = simulate(_decel_cycle(50, 0.5), ambient_temp_c=25.0, initial_soc=0.5).trace
    assert gentle["force_friction_brake_n"].abs().max() == pytest.approx(0.0, abs=1e-6)
    hard = simulate(_decel_cycle(100, 4.0), ambient_temp_c=25.0, initial_soc=0.5).trace
    braking = hard["force_friction_brake_n"] < -1.0
    assert braking.any()
    # the friction brake acts only where the demand exceeds the regen capability by > 10 Nm
    short = hard["regen_available_nm"] - hard["torque_demand_nm"]
    moving = hard["speed_mps"] > 0.5
    assert (short[braking & moving] > 10.0 - 1e-6).all()
    # and there the motor regenerates at its capability
    both = braking & moving
    assert np.allclose(hard.loc[both, "motor_torque_nm"], hard.loc[both, "regen_available_nm"])


def test_vehicle_stopped_means_no_motor_torque():
    tr = simulate("udds", ambient_temp_c=25.0, initial_soc=0.9).trace
    was_stopped = tr["speed_mps"].shift(1, fill_value=0.0) == 0  # at rest at the start of the step
    stopped = was_stopped & (tr["target_speed_mps"] == 0)
    assert stopped.sum() > 100
    assert (tr.loc[stopped, "motor_torque_nm"] == 0).all()
    # at rest the battery supplies the electrical loads only (i3_tum: 589 W auxiliary + the cabin climate)
    loads = (tr["power_aux_w"] + tr["battery_heater_power_w"] + tr.get("cabin_heater_power_w", 0.0)
             + tr.get("power_aircon_w", 0.0))
    assert np.allclose(tr.loc[stopped, "battery_power_w"], loads[stopped], rtol=1e-12, atol=1e-9)
    assert (tr.loc[stopped, "power_motor_elec_w"] == 0).all()


def test_regen_fraction_moves_braking_to_friction():
    full = simulate("udds", ambient_temp_c=25.0, initial_soc=0.9).summary
    none = simulate("udds", ambient_temp_c=25.0, initial_soc=0.9, regen_frac=0.0).summary
    assert none["regen_recovered_kwh"] < 0.02 * full["regen_recovered_kwh"]
    assert none["energy_breakdown_kwh"]["friction_braking"] > full["energy_breakdown_kwh"]["friction_braking"] + 0.3
    assert none["battery_energy_kwh"] > full["battery_energy_kwh"]


def test_lumped_thermal_heater_raises_temperature_as_computed():
    cfg = load_config("i3_stock")
    th = dataclasses.replace(cfg.thermal, mode="lumped", ua_ambient_w_per_k=1e-9)
    cfg = dataclasses.replace(cfg, thermal=th)
    n = 601
    parked = Cycle(name="parked", time_s=np.arange(n, dtype=float), speed_mps=np.zeros(n), grade_rad=np.zeros(n),
                   source="test")
    r = simulate(parked, cfg, ambient_temp_c=-20.0, initial_soc=0.8, battery_heater_power_w=2000.0)
    # dT = P t / C = 2000 W * 600 s / 2.3e5 J/K = 5.217 K (plus a tiny I^2 R contribution)
    assert r.summary["final_battery_temp_c"] - (-20.0) == pytest.approx(2000 * 600 / 2.3e5, rel=0.01)
    assert r.summary["energy_breakdown_kwh"]["battery_heater"] == pytest.approx(2000 * 600 / 3.6e6, rel=1e-6)


def test_lumped_pack_warms_by_self_heating_and_isothermal_stays_at_ambient():
    iso = simulate("us06", STOCK, ambient_temp_c=-20.0, initial_soc=0.9).summary
    cfg = dataclasses.replace(STOCK, thermal=dataclasses.replace(STOCK.thermal, mode="lumped"))
    lumped = simulate("us06", cfg, ambient_temp_c=-20.0, initial_soc=0.9).summary
    assert iso["final_battery_temp_c"] == -20.0
    heat_j = 3.6e6 * lumped["energy_breakdown_kwh"]["battery_loss"]
    assert lumped["final_battery_temp_c"] + 20.0 == pytest.approx(heat_j / 2.3e5, rel=0.05)


def test_study_pack_scaling_halves_resistance_and_doubles_capacity():
    s1 = simulate("udds", "i3_stock", ambient_temp_c=0.0, initial_soc=0.7).trace
    s2 = simulate("udds", "study_96s2p", ambient_temp_c=0.0, initial_soc=0.7).trace
    assert s2["r0_ohm"].iloc[0] == pytest.approx(s1["r0_ohm"].iloc[0] / 2, rel=1e-9)
    assert s2["ocv_v"].iloc[0] == pytest.approx(s1["ocv_v"].iloc[0], rel=1e-9)
    assert (0.7 - s2["soc"].iloc[-1]) < 0.55 * (0.7 - s1["soc"].iloc[-1])


def test_grade_costs_potential_energy():
    n = 301
    v = np.full(n, 15.0)
    grade = np.full(n, np.arctan(0.04))
    hill = Cycle(name="hill", time_s=np.arange(n, dtype=float), speed_mps=v, grade_rad=grade, source="test")
    s = simulate(hill, STOCK, ambient_temp_c=25.0, initial_soc=0.8).summary   # 1443 kg: STOCK
    expected_kwh = 1443 * GRAVITY_MPS2 * np.sin(grade[0]) * 15.0 * 300 / 3.6e6
    assert s["energy_breakdown_kwh"]["grade"] == pytest.approx(expected_kwh, rel=1e-6)
