"""Scalar results of a run: consumption, energy breakdown, battery statistics, trace following.

Energies in kWh, positive = energy spent. `battery_energy_kwh` is the chemical energy taken from the
cells (OCV x current: what SOC accounts for); consumption figures (Wh/km, kWh/100 km) use it, so battery
internal losses count as consumption, as in the study. The balance checked by the tests is
battery_energy = aero + rolling + grade + inertia + friction braking + drivetrain (differential) loss
+ motor loss + battery loss + aux + battery heater + cabin heater and A/C (`cabin_hvac`), less what the grid
supplies while plugged in.
"""

from __future__ import annotations

import numpy as np

from ev_gym.model.layout import OUT
from ev_gym.model.units import J_PER_KWH, mps_to_kmh

PERCENTILES = (5, 25, 50, 75, 90, 95, 99)
BREAKDOWN = {
    "aero": "power_aero_w", "rolling": "power_rolling_w", "grade": "power_grade_w",
    "inertia": "power_inertia_w", "friction_braking": "power_friction_brake_w",
    "drivetrain_loss": "power_diff_loss_w", "motor_loss": "power_motor_loss_w",
    "battery_loss": "battery_loss_w", "aux": "power_aux_w", "battery_heater": "battery_heater_power_w",
    "cabin_hvac": "power_cabin_hvac_w",
}


def energy_kwh(matrix: np.ndarray, column: str, dt_s: float) -> float:
    """Integral of one power column (W) over the run, in kWh."""
    return float(matrix[:, OUT[column]].sum() * dt_s / J_PER_KWH)


def energy_balance(matrix: np.ndarray, dt_s: float) -> dict[str, float]:
    """Both sides of the energy balance (kWh) and its relative residual."""
    spent = {key: energy_kwh(matrix, col, dt_s) for key, col in BREAKDOWN.items()}
    grid = energy_kwh(matrix, "power_grid_w", dt_s)
    unmet = energy_kwh(matrix, "unmet_power_w", dt_s)
    battery = energy_kwh(matrix, "battery_chem_power_w", dt_s)
    rhs = sum(spent.values()) - grid - unmet
    scale = max(abs(battery), 1e-12)
    return {"battery_energy_kwh": battery, "sum_of_terms_kwh": rhs, "grid_kwh": grid, "unmet_kwh": unmet,
            "residual_frac": (battery - rhs) / scale, **{f"{k}_kwh": v for k, v in spent.items()}}


def trace_following(matrix: np.ndarray, target_start_mps: float, dt_s: float, tolerance_mps: float) -> dict:
    """Speed-trace error: RMSE and max (km/h), distance-normalised mean abs error (frac), missed steps."""
    err = matrix[:, OUT["speed_error_mps"]]
    target = matrix[:, OUT["target_speed_mps"]]
    moving = np.abs(target).sum()
    return {
        "speed_rmse_kmh": float(mps_to_kmh(np.sqrt(np.mean(err**2)))),
        "speed_max_abs_error_kmh": float(mps_to_kmh(np.max(np.abs(err)))),
        "trace_error_frac": float(np.abs(err).sum() / moving) if moving > 0 else 0.0,
        "missed_trace_steps": int(np.sum(np.abs(err) > tolerance_mps)),
    }


def summarise(matrix: np.ndarray, time_s: np.ndarray, cycle, config, *, initial_soc: float,
              ambient_temp_c: float) -> dict:
    """The summary dict of `simulate` (see module docstring for conventions)."""
    dt_s = float(cycle.dt_s)
    speed = matrix[:, OUT["speed_mps"]]
    v_prev = np.concatenate(([cycle.speed_mps[0]], speed[:-1]))
    distance_km = float(np.sum(0.5 * (v_prev + speed)) * dt_s / 1000.0)
    balance = energy_balance(matrix, dt_s)
    battery_kwh = balance["battery_energy_kwh"]
    terminal_kwh = energy_kwh(matrix, "battery_power_w", dt_s)
    p_elec = matrix[:, OUT["power_motor_elec_w"]]
    current = matrix[:, OUT["battery_current_a"]]
    power = matrix[:, OUT["battery_power_w"]]
    limiter = matrix[:, OUT["limiter_state"]]
    per_km = 1000.0 / distance_km if distance_km > 0 else float("nan")
    summary = {
        "cycle": cycle.name, "config": config.name, "ambient_temp_c": float(ambient_temp_c),
        "pack": f"{config.battery.n_series}s{config.battery.n_parallel}p",
        "duration_s": float(time_s[-1] - cycle.time_s[0]), "distance_km": distance_km,
        "battery_energy_kwh": battery_kwh, "battery_terminal_energy_kwh": terminal_kwh,
        "wh_per_km": battery_kwh * per_km, "kwh_per_100km": battery_kwh * per_km / 10.0,
        "terminal_wh_per_km": terminal_kwh * per_km,
        "initial_soc": float(initial_soc), "final_soc": float(matrix[-1, OUT["soc"]]),
        "final_battery_temp_c": float(matrix[-1, OUT["battery_temp_c"]]),
        "regen_recovered_kwh": float(-np.minimum(p_elec, 0.0).sum() * dt_s / J_PER_KWH),
        "traction_energy_kwh": float(np.maximum(matrix[:, OUT["power_wheel_w"]], 0.0).sum() * dt_s / J_PER_KWH),
        "mean_r_int_ohm": float(np.mean(matrix[:, OUT["r_int_ohm"]])),
        "mean_r0_ohm": float(np.mean(matrix[:, OUT["r0_ohm"]])),
        "max_battery_power_kw": float(power.max() / 1000.0),
        "min_battery_power_kw": float(power.min() / 1000.0),
        "limiter_discharge_steps": int(np.sum(limiter > 0.5)),
        "limiter_charge_steps": int(np.sum(limiter < -0.5)),
        "current_percentiles_a": {p: float(v) for p, v in zip(PERCENTILES, np.percentile(current, PERCENTILES),
                                                            strict=True)},
        "power_percentiles_kw": {p: float(v) / 1000.0 for p, v in zip(PERCENTILES,
                                                                     np.percentile(power, PERCENTILES),
                                                                     strict=True)},
        "energy_breakdown_kwh": {k: balance[f"{k}_kwh"] for k in BREAKDOWN},
        "energy_balance_residual_frac": balance["residual_frac"],
    }
    summary.update(trace_following(matrix, float(cycle.speed_mps[0]), dt_s,
                                   config.driver.missed_trace_tolerance_mps))
    return summary
