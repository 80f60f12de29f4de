"""Driver: speed-targeting feedforward (inverse road load) + PID on the speed error (kernel stages).

The force demand at the wheels is F = e m (v_target_next - v) / dt + F_road(v_ff) + Kp err + Ki int + Kd d(err)/dt,
with v_ff the mean of the current and next target speed and err = target_now - v. At standstill with a zero
next target the vehicle is held (no demand, controller reset). The PID memory advances in `driver_advance`;
the integral is frozen (anti-windup) while the motor cannot deliver the demand (`O.torque_saturated`).
"""

from __future__ import annotations

from numba import njit

from ev_gym.model.layout import O, P, S
from ev_gym.model.motor import motor_torque_for_wheel_force_nm
from ev_gym.model.vehicle import road_load_at_n


@njit(cache=True)
def driver_demand(p, tab, s, o) -> None:
    """Stage: hold flag, wheel-force and motor-torque demand, predicted motor speed, PID candidates."""
    d, v = P.driver, P.vehicle
    v0, target_next, dt_s = s[S.speed_mps], o[O.target_speed_mps], o[O.dt_s]
    hold = v0 < p[d.standstill_speed_mps] and target_next < p[d.standstill_speed_mps]
    o[O.driver_hold] = 1.0 if hold else 0.0
    if hold:
        o[O.force_demand_n] = o[O.torque_demand_nm] = o[O.motor_speed_pred_radps] = 0.0
        o[O.pid_int_next_m] = o[O.pid_err_mps] = 0.0
        return
    e_m = p[v.inertia_factor] * p[v.mass_kg]
    v_avg_ff = 0.5 * (v0 + target_next)
    f_ff = e_m * (target_next - v0) / dt_s + road_load_at_n(p, o, v_avg_ff)
    err = o[O.target_now_mps] - v0
    limit = p[d.integral_limit_m]
    integral = min(max(s[S.pid_int_m] + err * dt_s, -limit), limit)
    f_dem = (f_ff + p[d.kp_n_per_mps] * err + p[d.ki_n_per_m] * integral
             + p[d.kd_ns2_per_m] * (err - s[S.pid_prev_err_mps]) / dt_s)
    o[O.force_demand_n] = f_dem
    o[O.torque_demand_nm] = motor_torque_for_wheel_force_nm(p, f_dem)
    o[O.motor_speed_pred_radps] = v_avg_ff * p[v.overall_ratio] / p[v.tyre_radius_m]
    o[O.pid_int_next_m], o[O.pid_err_mps] = integral, err


@njit(cache=True)
def driver_advance(p, s, o) -> None:
    """State: PID memory (reset while held; integral kept unless the motor saturated)."""
    if o[O.driver_hold] > 0.5:
        s[S.pid_int_m] = 0.0
        s[S.pid_prev_err_mps] = 0.0
        return
    if o[O.torque_saturated] < 0.5:
        s[S.pid_int_m] = o[O.pid_int_next_m]
    s[S.pid_prev_err_mps] = o[O.pid_err_mps]
