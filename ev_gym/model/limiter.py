"""Battery power limiter: power envelope from the voltage/current limits (feedforward + PI) and the motor torque
it allows.

Feedforward: P = I E - I^2 R with I from the voltage limit, bounded by the current limit (`battery.power_limit_w`),
E and R the step's effective source (`battery_source`). A PI on past terminal-voltage violations corrects it;
an optional charge-power cap derates linearly with battery temperature (limiter params). Kernel stages
`limiter_envelope`, `limiter_torque`, `limiter_advance`. Powers in W: discharge limit >= 0, charge limit <= 0.
"""

from __future__ import annotations

from numba import njit

from ev_gym.model.battery import power_limit_w
from ev_gym.model.layout import O, P, S
from ev_gym.model.motor import loss_map_speed_axis, max_torque_nm, motor_elec_power_on_axis_w

BISECTION_STEPS = 14


@njit(cache=True)
def torque_within_power_nm(p, tab, omega: float, torque_nm: float, power_bound_w: float, upper: bool) -> float:
    """Largest |torque| towards `torque_nm` with electrical power <= bound (upper) or >= bound (charge);
    bisection, the loss map's speed axis located once."""
    speed_axis = loss_map_speed_axis(p, omega)
    power = motor_elec_power_on_axis_w(p, tab, omega, speed_axis, torque_nm)
    if (upper and power <= power_bound_w) or ((not upper) and power >= power_bound_w):
        return torque_nm
    lo, hi = 0.0, torque_nm
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        power = motor_elec_power_on_axis_w(p, tab, omega, speed_axis, mid)
        if (upper and power <= power_bound_w) or ((not upper) and power >= power_bound_w):
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True)
def limiter_envelope(p, tab, s, o) -> None:
    """Stage: discharge and charge power limits (W) at the battery terminals for this step."""
    lim, bat = P.limiter, P.battery
    source_v, r_eff = o[O.source_voltage_v], o[O.r_eff_ohm]
    p_dis_ff = power_limit_w(source_v, r_eff, p[bat.pack_voltage_min_v], p[bat.pack_current_max_discharge_a])
    p_chg_ff = power_limit_w(source_v, r_eff, p[bat.pack_voltage_max_v], -p[bat.pack_current_max_charge_a])
    kp, ki = p[lim.kp_w_per_v], p[lim.ki_w_per_vs]
    o[O.limit_discharge_w] = max(0.0, p_dis_ff + kp * s[S.lim_dis_err_v] + ki * s[S.lim_dis_int_vs])
    derate_w = p[lim.charge_derate_slope_w_per_k] * (s[S.battery_temp_c] - p[lim.charge_derate_zero_temp_c])
    chg_cap = min(p[lim.charge_power_max_w], max(0.0, derate_w))
    o[O.limit_charge_w] = min(0.0, max(p_chg_ff + kp * s[S.lim_chg_err_v] + ki * s[S.lim_chg_int_vs], -chg_cap))


@njit(cache=True)
def limiter_torque(p, tab, s, o) -> None:
    """Stage: the motor torque the envelope (motor and battery power limit, minus the battery's loads) allows.

    Motoring: `motor_torque_nm` (<= demand), `torque_saturated` when short of the demand. Braking:
    `regen_available_nm` (the most negative regen torque), split by `braking.braking_split`.
    `limiter_state`: +1 discharge limit binding, -1 charge limit binding, 0 otherwise.
    """
    m = P.motor
    o[O.limiter_state] = o[O.regen_available_nm] = o[O.torque_saturated] = o[O.motor_torque_nm] = 0.0
    if o[O.driver_hold] > 0.5:
        return
    t_dem, omega = o[O.torque_demand_nm], o[O.motor_speed_pred_radps]
    loads_w = o[O.battery_loads_w]
    if t_dem >= 0.0:
        t_env = max_torque_nm(omega, p[m.torque_max_nm], p[m.power_peak_w], p[m.speed_max_radps])
        t_m = min(t_dem, t_env)
        t_lim = torque_within_power_nm(p, tab, omega, t_m, o[O.limit_discharge_w] - loads_w, True)
        if t_lim < t_m - 1e-9:
            o[O.limiter_state] = 1.0
        o[O.torque_saturated] = 1.0 if t_lim < t_dem - 1e-6 else 0.0
        o[O.motor_torque_nm] = t_lim
    else:
        t_env = -max_torque_nm(omega, p[m.regen_torque_max_nm], p[m.regen_power_max_w], p[m.speed_max_radps])
        t_min = torque_within_power_nm(p, tab, omega, t_env, o[O.limit_charge_w] - loads_w, False)
        o[O.regen_available_nm] = t_min
        if t_min > t_env + 1e-9 and t_dem < t_min:
            o[O.limiter_state] = -1.0


@njit(cache=True)
def limiter_advance(p, s, o) -> None:
    """State: PI memory; errors are violations only (<= 0 on discharge, >= 0 on charge)."""
    bat, dt_s, v_term = P.battery, o[O.dt_s], o[O.battery_voltage_v]
    v_min, v_max = p[bat.pack_voltage_min_v], p[bat.pack_voltage_max_v]
    s[S.lim_dis_err_v] = min(0.0, v_term - v_min)
    s[S.lim_dis_int_vs] = min(0.0, s[S.lim_dis_int_vs] + (v_term - v_min) * dt_s)
    s[S.lim_chg_err_v] = max(0.0, v_term - v_max)
    s[S.lim_chg_int_vs] = max(0.0, s[S.lim_chg_int_vs] + (v_term - v_max) * dt_s)
