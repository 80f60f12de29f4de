"""Scalar results of a run: consumption, energy breakdown, battery statistics, trace following.

Energies in kWh, positive = energy spent. `battery_energy_kwh` is the chemical energy taken from the
cells (OCV x current: what SOC accounts for); consumption figures (Wh/km, kWh/100 km) use it, so battery
internal losses count as consumption, as in the study. The balance checked by the tests is
battery_energy = aero + rolling + grade + inertia + friction braking + drivetrain (differential) loss
+ motor loss + battery loss + aux + battery heater + cabin heater and A/C (`cabin_hvac`), less what the grid
supplies while plugged in. `<stem>_kwh` for every stem of `ev_gym.model.integrals.POWER_INTEGRALS` (battery,
grid, battery heater, cabin heater energy) is the env's episode metric `<stem>_wh` / 1000 (one declared list).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ev_gym.model.integrals import POWER_INTEGRALS
from ev_gym.model.layout import OUT, O, namespace
from ev_gym.model.units import J_PER_KWH, mps_to_kmh

PERCENTILES = (5, 25, 50, 75, 90, 95, 99)
BREAKDOWN = {
    "aero": "power_aero_w", "rolling": "power_rolling_w", "grade": "power_grade_w",
    "inertia": "power_inertia_w", "friction_braking": "power_friction_brake_w",
    "drivetrain_loss": "power_diff_loss_w", "motor_loss": "power_motor_loss_w",
    "battery_loss": "battery_loss_w", "aux": "power_aux_w", "battery_heater": "battery_heater_power_w",
    "cabin_hvac": "power_cabin_hvac_w",
}


# Integrals of step-record power columns (W) the summary uses: the shared POWER_INTEGRALS (reported as
# `<stem>_kwh`, as the env's episode metrics report them in Wh), the breakdown, unmet demand and terminal power;
# then the other one-pass statistics: the names of the compiled reduction's result vector (`trace_statistics`).
INTEGRATED = tuple(dict.fromkeys((*(column for _, column in POWER_INTEGRALS), *BREAKDOWN.values(), "unmet_power_w",
                                  "battery_power_w")))
STATISTICS = ("regen_w_sum", "traction_w_sum", "r_int_ohm_sum", "r0_ohm_sum", "battery_power_max_w",
              "battery_power_min_w", "limiter_discharge_steps", "limiter_charge_steps", "speed_error_sq_sum",
              "speed_error_abs_max", "speed_error_abs_sum", "missed_trace_steps", "target_abs_sum", "speed_mean_sum")
ST = namespace("ST", (*(f"int_{c}" for c in INTEGRATED), *STATISTICS))
_INTEGRATED_IDX = np.array([OUT[c] for c in INTEGRATED], dtype=np.int64)
N_ST = len(ST)
_PERCENTILE_Q = np.array(PERCENTILES, dtype=np.float64)


@njit(cache=True)
def trace_statistics(m, v0_mps: float, tolerance_mps: float):
    """One pass over the step records `m` (n, N_OUT): the sums and extremes named by `ST`, and the current (A) and
    battery power (W) percentiles (PERCENTILES)."""
    n = m.shape[0]
    st = np.zeros(N_ST)
    st[ST.battery_power_max_w], st[ST.battery_power_min_w] = -np.inf, np.inf
    current, power = np.empty(n), np.empty(n)
    v_prev = v0_mps
    for k in range(n):
        for i in range(_INTEGRATED_IDX.size):
            st[i] += m[k, _INTEGRATED_IDX[i]]
        p_elec, p_wheel, p_batt = m[k, O.power_motor_elec_w], m[k, O.power_wheel_w], m[k, O.battery_power_w]
        st[ST.regen_w_sum] += min(p_elec, 0.0)
        st[ST.traction_w_sum] += max(p_wheel, 0.0)
        st[ST.r_int_ohm_sum] += m[k, O.r_int_ohm]
        st[ST.r0_ohm_sum] += m[k, O.r0_ohm]
        st[ST.battery_power_max_w] = max(st[ST.battery_power_max_w], p_batt)
        st[ST.battery_power_min_w] = min(st[ST.battery_power_min_w], p_batt)
        lim = m[k, O.limiter_state]
        st[ST.limiter_discharge_steps] += 1.0 if lim > 0.5 else 0.0
        st[ST.limiter_charge_steps] += 1.0 if lim < -0.5 else 0.0
        err = m[k, O.speed_error_mps]
        st[ST.speed_error_sq_sum] += err * err
        st[ST.speed_error_abs_max] = max(st[ST.speed_error_abs_max], abs(err))
        st[ST.speed_error_abs_sum] += abs(err)
        st[ST.missed_trace_steps] += 1.0 if abs(err) > tolerance_mps else 0.0
        st[ST.target_abs_sum] += abs(m[k, O.target_speed_mps])
        v = m[k, O.speed_mps]
        st[ST.speed_mean_sum] += 0.5 * (v_prev + v)
        v_prev = v
        current[k], power[k] = m[k, O.battery_current_a], p_batt
    return st, np.percentile(current, _PERCENTILE_Q), np.percentile(power, _PERCENTILE_Q)


def summarise(matrix: np.ndarray, time_s: np.ndarray, cycle, config, *, initial_soc: float,
              ambient_temp_c: float) -> dict:
    """The summary dict of `simulate` (see module docstring for conventions), from one compiled pass."""
    dt_s = float(cycle.dt_s)
    st, current_pct, power_pct = trace_statistics(matrix, float(cycle.speed_mps[0]),
                                                  float(config.driver.missed_trace_tolerance_mps))
    kwh = {c: float(st[i]) * dt_s / J_PER_KWH for i, c in enumerate(INTEGRATED)}
    spent = {key: kwh[col] for key, col in BREAKDOWN.items()}
    integrals_kwh = {f"{stem}_kwh": kwh[column] for stem, column in POWER_INTEGRALS}
    battery_kwh, grid_kwh, unmet_kwh = kwh["battery_chem_power_w"], kwh["power_grid_w"], kwh["unmet_power_w"]
    rhs = sum(spent.values()) - grid_kwh - unmet_kwh
    distance_km = float(st[ST.speed_mean_sum]) * dt_s / 1000.0
    terminal_kwh = kwh["battery_power_w"]
    n = matrix.shape[0]
    per_km = 1000.0 / distance_km if distance_km > 0 else float("nan")
    moving = float(st[ST.target_abs_sum])
    summary = {
        "cycle": cycle.name, "config": config.name, "ambient_temp_c": float(ambient_temp_c),
        "pack": f"{config.battery.n_series}s{config.battery.n_parallel}p",
        "duration_s": float(time_s[-1] - cycle.time_s[0]), "distance_km": distance_km,
        **integrals_kwh, "battery_terminal_energy_kwh": terminal_kwh,
        "wh_per_km": battery_kwh * per_km, "kwh_per_100km": battery_kwh * per_km / 10.0,
        "terminal_wh_per_km": terminal_kwh * per_km,
        "initial_soc": float(initial_soc), "final_soc": float(matrix[-1, OUT["soc"]]),
        "final_battery_temp_c": float(matrix[-1, OUT["battery_temp_c"]]),
        "regen_recovered_kwh": float(-st[ST.regen_w_sum]) * dt_s / J_PER_KWH,
        "traction_energy_kwh": float(st[ST.traction_w_sum]) * dt_s / J_PER_KWH,
        "mean_r_int_ohm": float(st[ST.r_int_ohm_sum]) / n, "mean_r0_ohm": float(st[ST.r0_ohm_sum]) / n,
        "max_battery_power_kw": float(st[ST.battery_power_max_w]) / 1000.0,
        "min_battery_power_kw": float(st[ST.battery_power_min_w]) / 1000.0,
        "limiter_discharge_steps": int(st[ST.limiter_discharge_steps]),
        "limiter_charge_steps": int(st[ST.limiter_charge_steps]),
        "current_percentiles_a": {p: float(v) for p, v in zip(PERCENTILES, current_pct, strict=True)},
        "power_percentiles_kw": {p: float(v) / 1000.0 for p, v in zip(PERCENTILES, power_pct, strict=True)},
        "energy_breakdown_kwh": spent,
        "energy_balance_residual_frac": (battery_kwh - rhs) / max(abs(battery_kwh), 1e-12),
        "speed_rmse_kmh": float(mps_to_kmh(np.sqrt(st[ST.speed_error_sq_sum] / n))),
        "speed_max_abs_error_kmh": float(mps_to_kmh(st[ST.speed_error_abs_max])),
        "trace_error_frac": float(st[ST.speed_error_abs_sum]) / moving if moving > 0 else 0.0,
        "missed_trace_steps": int(st[ST.missed_trace_steps]),
    }
    return summary
