"""Hand-computed values of each component (vehicle body, motor, battery, limiter)."""

import math

import numpy as np
import pytest

from ev_gym.model.battery import current_for_power_a, power_limit_w, rc_mean_coeffs, rc_step_v, terminal_voltage_v
from ev_gym.model.motor import build_loss_map, efficiency_frac, loss_w, max_torque_nm, motor_elec_power_w
from ev_gym.model.pack import pack
from ev_gym.model.params import GRAVITY_MPS2, ModelConfig, MotorParams, VehicleParams
from ev_gym.model.vehicle import aero_force_n, air_density_kgpm3, grade_force_n, rolling_force_n


def test_air_density_from_temperature_and_pressure():
    # rho = p / (R T): 101325 / (287.05 * 273.15) = 1.29229 kg/m^3 at 0 degC
    assert air_density_kgpm3(273.15, 101325.0) == pytest.approx(1.29229, rel=1e-4)
    assert air_density_kgpm3(253.15, 101325.0) / air_density_kgpm3(298.15, 101325.0) == pytest.approx(298.15 / 253.15)


def test_aero_force_with_headwind():
    # 0.5 * 1.2 * 0.29 * 2.38 * (20 + 5)^2 = 258.825 N
    assert aero_force_n(1.2, 0.29, 2.38, 20.0, 5.0) == pytest.approx(258.825)
    assert aero_force_n(1.2, 0.29, 2.38, 0.0, -5.0) == pytest.approx(-0.5 * 1.2 * 0.29 * 2.38 * 25)


def test_rolling_resistance_with_lift_and_speed_term():
    v, rho, cl, area = 30.0, 1.2, 0.1, 2.38
    normal = 1443 * GRAVITY_MPS2 * math.cos(0.02) - 0.5 * rho * cl * area * v * v
    expected = normal * (0.015 + 5.2e-7 * v * v)
    assert rolling_force_n(1443.0, math.cos(0.02), rho, cl, area, v, 0.0, 0.015, 5.2e-7) == pytest.approx(expected)
    # by hand: (14148.2 N weight - 128.5 N lift) * (0.015 + 0.000468) = 216.86 N
    assert expected == pytest.approx((14148.2 - 128.52) * 0.015468, rel=1e-4)
    assert rolling_force_n(1443.0, 1.0, rho, cl, area, 0.0, 0.0, 0.015, 5.2e-7) == 0.0


def test_grade_force():
    expected_n = 1443 * GRAVITY_MPS2 * 0.05 / math.sqrt(1.0025)  # sin(atan(0.05)) = 0.05 / sqrt(1 + 0.05^2)
    assert grade_force_n(1443.0, math.sin(math.atan(0.05))) == pytest.approx(expected_n)


def test_inertia_factor_eq2():
    v = VehicleParams()
    mr2 = 1443 * 0.3498**2
    assert v.inertia_factor == pytest.approx(1 + 2 * 1.25 / mr2 + 0.045 * 9.7**2 / mr2)
    assert 1.03 < v.inertia_factor < 1.05


def test_tyre_radius_from_size_code():
    # 155/70 R19: rim 19 in / 2 + 70 % of 155 mm sidewall
    assert VehicleParams().tyre_radius_m == pytest.approx((19 * 25.4 / 2 + 0.7 * 155) / 1000, abs=1e-4)


def test_motor_torque_envelope():
    m = MotorParams()
    w_1000rpm = 1000 * 2 * math.pi / 60
    w_8000rpm = 8000 * 2 * math.pi / 60
    assert max_torque_nm(w_1000rpm, 250.0, 125e3, m.speed_max_radps) == 250.0
    assert max_torque_nm(w_8000rpm, 250.0, 125e3, m.speed_max_radps) == pytest.approx(125e3 / w_8000rpm)
    assert max_torque_nm(m.speed_max_radps * 1.01, 250.0, 125e3, m.speed_max_radps) == 0.0
    # regen envelope: 50 kW at 6000 rpm -> 79.6 Nm
    assert max_torque_nm(6000 * 2 * math.pi / 60, 250.0, 50e3, m.speed_max_radps) == pytest.approx(79.577, rel=1e-4)


def test_motor_loss_model_and_efficiency_convention():
    m = MotorParams()
    w, t = 500.0, 100.0
    expected = 0.048 * t * t + 0.0385 * w**1.5 + 2e-7 * w**3 + 100 + 0.01 * t * w
    assert float(loss_w(m, w, t)) == pytest.approx(expected)
    eta_m = float(efficiency_frac(m, w, t))
    eta_g = float(efficiency_frac(m, w, -t))
    assert eta_m == pytest.approx(t * w / (t * w + expected))
    assert 0.9 < eta_m < 0.99 and 0.9 < eta_g < 0.99
    # the kernel's map reproduces the model at a grid node: P_elec = P_mech / eta (motoring), * eta (generating)
    cfg = ModelConfig()
    packed = pack(cfg)
    loss_map = build_loss_map(m)
    iw, it = 20, 45
    w_node, t_node = loss_map.speed_grid_radps[iw], loss_map.torque_grid_nm[it]
    p_mech = w_node * t_node
    eta = float(efficiency_frac(m, w_node, t_node))
    assert motor_elec_power_w(packed.p, packed.tab, w_node, t_node) == pytest.approx(p_mech / eta, rel=1e-9)
    eta_gen = float(efficiency_frac(m, w_node, -t_node))
    assert motor_elec_power_w(packed.p, packed.tab, w_node, -t_node) == pytest.approx(-p_mech * eta_gen, rel=1e-9)


def test_peak_efficiency_is_plausible():
    eta = build_loss_map(MotorParams()).efficiency_frac()
    assert 0.94 < np.nanmax(eta) < 0.975


def test_rc_step_is_exact_for_constant_current():
    r1, c1, i, dt = 0.002, 20000.0, 100.0, 7.0
    tau = r1 * c1
    v = rc_step_v(0.05, i, r1, c1, dt)
    assert v == pytest.approx(0.05 * math.exp(-dt / tau) + r1 * i * (1 - math.exp(-dt / tau)))
    # the mean over the step: offset + slope * i equals the numerical average of the exact solution
    offset, slope, decay = rc_mean_coeffs(0.05, r1, c1, dt)
    assert decay == pytest.approx(math.exp(-dt / tau))
    ts = np.linspace(0, dt, 20001)
    exact = 0.05 * np.exp(-ts / tau) + r1 * i * (1 - np.exp(-ts / tau))
    assert offset + slope * i == pytest.approx(np.trapezoid(exact, ts) / dt, rel=1e-8)


def test_terminal_voltage_and_power_solution():
    assert terminal_voltage_v(360.0, 2.0, 100.0, 0.1) == pytest.approx(348.0)
    current, ok = current_for_power_a(30e3, 360.0, 0.2)
    assert ok and current * (360.0 - 0.2 * current) == pytest.approx(30e3)
    # charging: negative power -> negative current
    current, ok = current_for_power_a(-20e3, 360.0, 0.2)
    assert ok and current < 0 and current * (360.0 - 0.2 * current) == pytest.approx(-20e3)
    # beyond E^2 / 4R = 162 kW no current delivers it
    current, ok = current_for_power_a(170e3, 360.0, 0.2)
    assert not ok and current == pytest.approx(900.0)


def test_power_limiter_feedforward():
    # I = (360 - 288)/0.2 = 360 A within 410 A: P = 360*360 - 360^2*0.2 = 103680 W
    assert power_limit_w(360.0, 0.2, 288.0, 410.0) == pytest.approx(103680.0)
    # current limit binds: I = 200 A
    assert power_limit_w(360.0, 0.2, 288.0, 200.0) == pytest.approx(200 * 360 - 200**2 * 0.2)
    # charge: I = (360 - 398.4)/0.2 = -192 A, bounded by -180 A
    assert power_limit_w(360.0, 0.2, 398.4, -180.0) == pytest.approx(-180 * 360 - 180**2 * 0.2)
