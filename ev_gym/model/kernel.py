"""The simulation kernel: one time step of the whole powertrain, shared by every user.

`step` advances the state by dt: driver (feedforward inverse road load + PID) -> motor envelope ->
battery power limiter (feedforward + PI) -> regenerative braking rule -> vehicle dynamics ->
motor losses -> battery (RC circuit, coulomb counting) -> battery temperature. `run_cycle` loops it
over a speed trace. `simulate`, the Gymnasium env, the vector env, calibration and benchmarks all
call these two functions: there is no second copy of the physics.

Step inputs are means over the step [t, t+dt]; outputs (layout.OUT) are step means, except
`speed_mps`, `soc`, `v_rc_v`, `battery_temp_c` which are end-of-step values.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ev_gym.model.battery import cell_parameters, current_for_power_a, power_limit_w, rc_mean_coeffs
from ev_gym.model.layout import BATTERY_SLICE, N_OUT, OUT, PARAM, STATE
from ev_gym.model.lookup import interp2
from ev_gym.model.motor import max_torque_nm
from ev_gym.model.units import ZERO_C_IN_K
from ev_gym.model.vehicle import aero_force_n, air_density_kgpm3, grade_force_n, road_load_n, rolling_force_n

# Parameter indices as compile-time constants.
_P = PARAM
P_MASS, P_E, P_CD = _P["mass_kg"], _P["inertia_factor"], _P["drag_coeff"]
P_A, P_CL = _P["frontal_area_m2"], _P["lift_coeff"]
P_F, P_K, P_RATIO, P_R, P_ETA = _P["rolling_f"], _P["k_s2pm2"], _P["ratio"], _P["tyre_radius_m"], _P["diff_eff_frac"]
P_PRESS, P_WIND = _P["pressure_pa"], _P["wind_mps"]
P_TMAX, P_PMAX, P_WMAX, P_PREG, P_TREG = (_P["torque_max_nm"], _P["power_peak_w"], _P["speed_max_radps"],
                                          _P["regen_power_max_w"], _P["regen_torque_max_nm"])
P_LOFF, P_LW0, P_LDW, P_LNW, P_LT0, P_LDT, P_LNT = (_P["loss_off"], _P["loss_w0"], _P["loss_dw"], _P["loss_nw"],
                                                    _P["loss_t0"], _P["loss_dt"], _P["loss_nt"])
P_CAP, P_VMIN, P_VMAX, P_IDIS, P_ICHG = (_P["capacity_as"], _P["v_min_v"], _P["v_max_v"], _P["i_max_dis_a"],
                                         _P["i_max_chg_a"])
P_BAT0, P_BAT1 = BATTERY_SLICE.start, BATTERY_SLICE.stop
P_LUMPED, P_HCAP, P_UA, P_HMAX, P_HEFF = (_P["thermal_lumped"], _P["heat_cap_j_per_k"], _P["ua_w_per_k"],
                                          _P["heater_max_w"], _P["heater_eff_frac"])
P_KP, P_KI, P_KD = _P["kp_n_per_mps"], _P["ki_n_per_m"], _P["kd_ns2_per_m"]
P_ILIM, P_VSTAND = _P["int_lim_m"], _P["v_stand_mps"]
P_MARGIN, P_LKP, P_LKI = _P["regen_margin_nm"], _P["lim_kp_w_per_v"], _P["lim_ki_w_per_vs"]
P_CHGMAX, P_CHGZERO, P_CHGSLOPE, P_AUX = _P["chg_max_w"], _P["chg_zero_c"], _P["chg_slope_w_per_k"], _P["aux_w"]

_S = STATE
S_V, S_SOC, S_VRC, S_TB = _S["speed_mps"], _S["soc"], _S["v_rc_v"], _S["battery_temp_c"]
S_PINT, S_PERR = _S["pid_int_m"], _S["pid_prev_err_mps"]
S_LDI, S_LDE, S_LCI, S_LCE = _S["lim_dis_int_vs"], _S["lim_dis_err_v"], _S["lim_chg_int_vs"], _S["lim_chg_err_v"]
S_DIST, S_NCT, S_NCS, S_NUN = _S["distance_m"], _S["n_clamp_temp"], _S["n_clamp_soc"], _S["n_unmet"]

# Output indices as compile-time constants.
O_TARGET_SPEED_MPS = OUT["target_speed_mps"]
O_SPEED_MPS = OUT["speed_mps"]
O_ACCEL_MPS2 = OUT["accel_mps2"]
O_SPEED_ERROR_MPS = OUT["speed_error_mps"]
O_GRADE_RAD = OUT["grade_rad"]
O_FORCE_AERO_N = OUT["force_aero_n"]
O_FORCE_ROLLING_N = OUT["force_rolling_n"]
O_FORCE_GRADE_N = OUT["force_grade_n"]
O_FORCE_INERTIA_N = OUT["force_inertia_n"]
O_FORCE_MOTOR_WHEEL_N = OUT["force_motor_wheel_n"]
O_FORCE_FRICTION_BRAKE_N = OUT["force_friction_brake_n"]
O_TORQUE_DEMAND_NM = OUT["torque_demand_nm"]
O_MOTOR_TORQUE_NM = OUT["motor_torque_nm"]
O_MOTOR_SPEED_RADPS = OUT["motor_speed_radps"]
O_POWER_AERO_W = OUT["power_aero_w"]
O_POWER_ROLLING_W = OUT["power_rolling_w"]
O_POWER_GRADE_W = OUT["power_grade_w"]
O_POWER_INERTIA_W = OUT["power_inertia_w"]
O_POWER_WHEEL_W = OUT["power_wheel_w"]
O_POWER_FRICTION_BRAKE_W = OUT["power_friction_brake_w"]
O_POWER_DIFF_LOSS_W = OUT["power_diff_loss_w"]
O_POWER_MOTOR_MECH_W = OUT["power_motor_mech_w"]
O_POWER_MOTOR_LOSS_W = OUT["power_motor_loss_w"]
O_POWER_MOTOR_ELEC_W = OUT["power_motor_elec_w"]
O_POWER_AUX_W = OUT["power_aux_w"]
O_POWER_HEATER_W = OUT["power_heater_w"]
O_POWER_GRID_W = OUT["power_grid_w"]
O_BATTERY_POWER_W = OUT["battery_power_w"]
O_BATTERY_CHEM_POWER_W = OUT["battery_chem_power_w"]
O_BATTERY_LOSS_W = OUT["battery_loss_w"]
O_BATTERY_HEAT_W = OUT["battery_heat_w"]
O_BATTERY_CURRENT_A = OUT["battery_current_a"]
O_BATTERY_VOLTAGE_V = OUT["battery_voltage_v"]
O_OCV_V = OUT["ocv_v"]
O_V_RC_V = OUT["v_rc_v"]
O_R0_OHM = OUT["r0_ohm"]
O_R1_OHM = OUT["r1_ohm"]
O_R_INT_OHM = OUT["r_int_ohm"]
O_SOC = OUT["soc"]
O_BATTERY_TEMP_C = OUT["battery_temp_c"]
O_LIMIT_DISCHARGE_W = OUT["limit_discharge_w"]
O_LIMIT_CHARGE_W = OUT["limit_charge_w"]
O_LIMITER_STATE = OUT["limiter_state"]
O_REGEN_AVAILABLE_NM = OUT["regen_available_nm"]
O_CLAMP_FLAGS = OUT["clamp_flags"]
O_UNMET_POWER_W = OUT["unmet_power_w"]
BISECTION_STEPS = 14


@njit(cache=True)
def motor_loss_w(p, tab, omega_radps: float, torque_nm: float) -> float:
    """Loss-map value (W) at (speed, torque); the map spans the whole envelope."""
    value, _ = interp2(tab, int(p[P_LOFF]), abs(omega_radps), p[P_LW0], p[P_LDW], int(p[P_LNW]), torque_nm,
                       p[P_LT0], p[P_LDT], int(p[P_LNT]))
    return value


@njit(cache=True)
def motor_elec_power_w(p, tab, omega_radps: float, torque_nm: float) -> float:
    """Electrical input power (W) = mechanical + losses; negative when generating net power."""
    if torque_nm == 0.0 and omega_radps == 0.0:
        return 0.0
    return torque_nm * omega_radps + motor_loss_w(p, tab, omega_radps, torque_nm)


@njit(cache=True)
def _torque_within_power(p, tab, omega: float, torque_nm: float, power_bound_w: float, upper: bool) -> float:
    """Largest |torque| towards `torque_nm` with electrical power <= bound (upper) or >= bound (charge)."""
    power = motor_elec_power_w(p, tab, omega, torque_nm)
    if (upper and power <= power_bound_w) or ((not upper) and power >= power_bound_w):
        return torque_nm
    lo, hi = 0.0, torque_nm
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        power = motor_elec_power_w(p, tab, omega, mid)
        if (upper and power <= power_bound_w) or ((not upper) and power >= power_bound_w):
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True)
def wheel_force_from_motor_n(p, torque_nm: float) -> float:
    """Force at the tyres (N) of a motor torque: x eta when motoring, / eta when generating."""
    if torque_nm >= 0.0:
        return torque_nm * p[P_RATIO] * p[P_ETA] / p[P_R]
    return torque_nm * p[P_RATIO] / (p[P_ETA] * p[P_R])


@njit(cache=True)
def motor_torque_for_wheel_force_nm(p, force_n: float) -> float:
    """Inverse of `wheel_force_from_motor_n` (Nm)."""
    if force_n >= 0.0:
        return force_n * p[P_R] / (p[P_RATIO] * p[P_ETA])
    return force_n * p[P_R] * p[P_ETA] / p[P_RATIO]


@njit(cache=True)
def _road_n(p, cos_a: float, sin_a: float, rho: float, speed: float) -> float:
    return road_load_n(p[P_MASS], cos_a, sin_a, rho, p[P_CD], p[P_CL], p[P_A], speed, p[P_WIND], p[P_F], p[P_K])


@njit(cache=True)
def step(p, tab, s, o, target_now_mps: float, target_next_mps: float, grade_rad: float,
         ambient_temp_c: float, extra_load_w: float, heater_w: float, regen_frac: float,
         grid_supply: float, dt_s: float) -> None:
    """Advance state `s` by dt_s (s) in place and write the step's outputs into `o`.

    extra_load_w: electrical load beyond the constant aux (W, e.g. cabin heater), drawn from the
    battery unless `grid_supply` > 0.5 (plugged in: aux and heater come from the grid).
    heater_w: battery heater electrical power (W), clipped to [0, heater_power_max_w].
    regen_frac: fraction (0..1) of the available regenerative torque used; friction brakes the rest.
    """
    v0, soc, vrc, tb = s[S_V], s[S_SOC], s[S_VRC], s[S_TB]
    mass, e_m = p[P_MASS], p[P_E] * p[P_MASS]
    rho = air_density_kgpm3(ambient_temp_c + ZERO_C_IN_K, p[P_PRESS])
    cos_a, sin_a = math.cos(grade_rad), math.sin(grade_rad)

    # Battery state -> parameters, effective source and resistance over this step.
    ocv, r0, r1, c1, clamp = cell_parameters(tab, p[P_BAT0:P_BAT1], tb, soc)
    if clamp & 1:
        s[S_NCT] += 1.0
    if clamp & 2:
        s[S_NCS] += 1.0
    vrc_off, r_rc, decay = rc_mean_coeffs(vrc, r1, c1, dt_s)
    source_v, r_eff = ocv - vrc_off, r0 + r_rc

    # Battery power limiter: feedforward at the voltage/current limits + PI on past violations.
    p_dis_ff = power_limit_w(source_v, r_eff, p[P_VMIN], p[P_IDIS])
    p_chg_ff = power_limit_w(source_v, r_eff, p[P_VMAX], -p[P_ICHG])
    lim_dis = max(0.0, p_dis_ff + p[P_LKP] * s[S_LDE] + p[P_LKI] * s[S_LDI])
    chg_cap = min(p[P_CHGMAX], max(0.0, p[P_CHGSLOPE] * (tb - p[P_CHGZERO])))
    lim_chg = min(0.0, max(p_chg_ff + p[P_LKP] * s[S_LCE] + p[P_LKI] * s[S_LCI], -chg_cap))

    heater = min(max(heater_w, 0.0), p[P_HMAX])
    loads_w = p[P_AUX] + max(extra_load_w, 0.0) + heater
    battery_loads_w = 0.0 if grid_supply > 0.5 else loads_w

    # Driver: hold at standstill, else feedforward + PID force demand at the wheels.
    hold = v0 < p[P_VSTAND] and target_next_mps < p[P_VSTAND]
    limiter_state = 0.0
    regen_available = 0.0
    f_motor = 0.0
    f_brake = 0.0
    t_dem = 0.0
    t_m = 0.0
    if hold:
        s[S_PINT] = 0.0
        s[S_PERR] = 0.0
        v1 = 0.0
        f_brake = -max(grade_force_n(mass, sin_a), 0.0)  # what the brakes hold (no work)
    else:
        v_avg_ff = 0.5 * (v0 + target_next_mps)
        f_ff = e_m * (target_next_mps - v0) / dt_s + _road_n(p, cos_a, sin_a, rho, v_avg_ff)
        err = target_now_mps - v0
        integral = min(max(s[S_PINT] + err * dt_s, -p[P_ILIM]), p[P_ILIM])
        f_dem = f_ff + p[P_KP] * err + p[P_KI] * integral + p[P_KD] * (err - s[S_PERR]) / dt_s
        omega_pred = v_avg_ff * p[P_RATIO] / p[P_R]
        t_dem = motor_torque_for_wheel_force_nm(p, f_dem)
        saturated = False
        if t_dem >= 0.0:
            t_env = max_torque_nm(omega_pred, p[P_TMAX], p[P_PMAX], p[P_WMAX])
            t_m = min(t_dem, t_env)
            t_lim = _torque_within_power(p, tab, omega_pred, t_m, lim_dis - battery_loads_w, True)
            if t_lim < t_m - 1e-9:
                limiter_state = 1.0
            saturated = t_lim < t_dem - 1e-6
            t_m = t_lim
            f_motor = wheel_force_from_motor_n(p, t_m)
        else:
            t_env = -max_torque_nm(omega_pred, p[P_TREG], p[P_PREG], p[P_WMAX])
            t_min = _torque_within_power(p, tab, omega_pred, t_env, lim_chg - battery_loads_w, False)
            regen_available = t_min
            if t_min > t_env + 1e-9 and t_dem < t_min:
                limiter_state = -1.0
            if t_min > t_dem + p[P_MARGIN]:
                t_regen, t_friction = t_min, t_dem - t_min      # friction brakes assist
            else:
                t_regen, t_friction = max(t_dem, t_min), 0.0    # regenerative braking only
            frac = min(max(regen_frac, 0.0), 1.0)
            t_m = frac * t_regen
            t_friction += t_regen - t_m
            f_motor = wheel_force_from_motor_n(p, t_m)
            f_brake = wheel_force_from_motor_n(p, t_friction)
        if not saturated:
            s[S_PINT] = integral
        s[S_PERR] = err
        # Vehicle dynamics: e m dv/dt = F_motor + F_brake - F_road(v_mean), fixed point on v_mean.
        v1 = target_next_mps
        for _ in range(3):
            f_road = _road_n(p, cos_a, sin_a, rho, 0.5 * (v0 + v1))
            v1 = v0 + (f_motor + f_brake - f_road) * dt_s / e_m
        if v1 < 0.0:  # stopped within the step: brakes take what is not needed
            v1 = 0.0
            f_road = _road_n(p, cos_a, sin_a, rho, 0.5 * v0)
            f_brake = min(0.0, f_road - e_m * v0 / dt_s - f_motor)

    v_mean = 0.5 * (v0 + v1)
    f_aero = aero_force_n(rho, p[P_CD], p[P_A], v_mean, p[P_WIND])
    f_roll = rolling_force_n(mass, cos_a, rho, p[P_CL], p[P_A], v_mean, p[P_WIND], p[P_F], p[P_K])
    f_grade = grade_force_n(mass, sin_a)
    f_inertia = e_m * (v1 - v0) / dt_s
    if hold:
        f_grade_power = 0.0
    else:
        f_grade_power = f_grade

    # Motor at the actual mean speed.
    omega = v_mean * p[P_RATIO] / p[P_R]
    p_mech = t_m * omega
    p_loss = 0.0 if hold else motor_loss_w(p, tab, omega, t_m)
    p_elec = p_mech + p_loss
    p_wheel = f_motor * v_mean

    # Battery: current delivering the mean terminal power, exact RC mean, coulomb counting.
    p_term = p_elec + battery_loads_w
    current, feasible = current_for_power_a(p_term, source_v, r_eff)
    unmet = 0.0
    if not feasible:
        s[S_NUN] += 1.0
        unmet = p_term - current * (source_v - r_eff * current)
    vrc_mean = vrc_off + r_rc * current
    v_term = ocv - vrc_mean - r0 * current
    p_batt_loss = r0 * current * current + vrc_mean * current
    s[S_VRC] = vrc * decay + r1 * current * (1.0 - decay)
    s[S_SOC] = soc - current * dt_s / p[P_CAP]

    # Battery temperature: isothermal (study) or lumped with exact exponential exchange.
    heat_w = r0 * current * current + vrc_mean * current + p[P_HEFF] * heater
    if p[P_LUMPED] > 0.5:
        k = math.exp(-p[P_UA] * dt_s / p[P_HCAP])
        s[S_TB] = ambient_temp_c + (tb - ambient_temp_c) * k + heat_w / p[P_UA] * (1.0 - k)
    else:
        s[S_TB] = ambient_temp_c

    # Limiter PI memory: errors are violations only (<= 0 on discharge, >= 0 on charge).
    s[S_LDE] = min(0.0, v_term - p[P_VMIN])
    s[S_LDI] = min(0.0, s[S_LDI] + (v_term - p[P_VMIN]) * dt_s)
    s[S_LCE] = max(0.0, v_term - p[P_VMAX])
    s[S_LCI] = max(0.0, s[S_LCI] + (v_term - p[P_VMAX]) * dt_s)
    s[S_V] = v1
    s[S_DIST] += v_mean * dt_s

    o[O_TARGET_SPEED_MPS] = target_next_mps
    o[O_SPEED_MPS] = v1
    o[O_ACCEL_MPS2] = (v1 - v0) / dt_s
    o[O_SPEED_ERROR_MPS] = target_next_mps - v1
    o[O_GRADE_RAD] = grade_rad
    o[O_FORCE_AERO_N] = f_aero
    o[O_FORCE_ROLLING_N] = f_roll
    o[O_FORCE_GRADE_N] = f_grade
    o[O_FORCE_INERTIA_N] = f_inertia
    o[O_FORCE_MOTOR_WHEEL_N] = f_motor
    o[O_FORCE_FRICTION_BRAKE_N] = f_brake
    o[O_TORQUE_DEMAND_NM] = t_dem
    o[O_MOTOR_TORQUE_NM] = t_m
    o[O_MOTOR_SPEED_RADPS] = omega
    o[O_POWER_AERO_W] = f_aero * v_mean
    o[O_POWER_ROLLING_W] = f_roll * v_mean
    o[O_POWER_GRADE_W] = f_grade_power * v_mean
    o[O_POWER_INERTIA_W] = f_inertia * v_mean
    o[O_POWER_WHEEL_W] = p_wheel
    o[O_POWER_FRICTION_BRAKE_W] = -f_brake * v_mean
    o[O_POWER_DIFF_LOSS_W] = p_mech - p_wheel
    o[O_POWER_MOTOR_MECH_W] = p_mech
    o[O_POWER_MOTOR_LOSS_W] = p_loss
    o[O_POWER_MOTOR_ELEC_W] = p_elec
    o[O_POWER_AUX_W] = loads_w - heater
    o[O_POWER_HEATER_W] = heater
    o[O_POWER_GRID_W] = loads_w - battery_loads_w
    o[O_BATTERY_POWER_W] = v_term * current
    o[O_BATTERY_CHEM_POWER_W] = ocv * current
    o[O_BATTERY_LOSS_W] = p_batt_loss
    o[O_BATTERY_HEAT_W] = heat_w - p[P_HEFF] * heater
    o[O_BATTERY_CURRENT_A] = current
    o[O_BATTERY_VOLTAGE_V] = v_term
    o[O_OCV_V] = ocv
    o[O_V_RC_V] = s[S_VRC]
    o[O_R0_OHM] = r0
    o[O_R1_OHM] = r1
    o[O_R_INT_OHM] = r0 + r1
    o[O_SOC] = s[S_SOC]
    o[O_BATTERY_TEMP_C] = s[S_TB]
    o[O_LIMIT_DISCHARGE_W] = lim_dis
    o[O_LIMIT_CHARGE_W] = lim_chg
    o[O_LIMITER_STATE] = limiter_state
    o[O_REGEN_AVAILABLE_NM] = regen_available
    o[O_CLAMP_FLAGS] = float(clamp)
    o[O_UNMET_POWER_W] = unmet


@njit(cache=True)
def run_cycle(p, tab, s, target_mps, grade_rad, ambient_temp_c: float, extra_load_w, heater_w, regen_frac,
              dt_s: float, trace) -> None:
    """Run `step` over a speed trace (n samples -> n-1 steps); row k of `trace` is step k -> k+1.

    Per-step input arrays (extra_load_w, heater_w, regen_frac, grade_rad) have n-1 entries.
    """
    o = np.zeros(N_OUT)
    for k in range(target_mps.size - 1):
        step(p, tab, s, o, target_mps[k], target_mps[k + 1], grade_rad[k], ambient_temp_c, extra_load_w[k],
             heater_w[k], regen_frac[k], 0.0, dt_s)
        trace[k, :] = o
