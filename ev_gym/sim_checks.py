"""Checks of the arguments of `ev_gym.simulate.simulate` before the kernel runs.

Errors (`ConfigError`): an argument of the wrong kind (a string, a list or a bool where a number is due,
a cycle that is neither a Cycle, a name nor a path); ambient pressure outside
[`PRESSURE_RANGE_PA`] (no road lies there; 0 Pa is a unit mistake); wind speed not finite or above
`MAX_WIND_MPS`; a cycle step above `MAX_DT_S` (the driver model's PID and the preview are tuned for
steps up to 10 s, the env's limit too); a grade at or beyond 90 degrees.
Notes (listed in `summary["notes"]`, the run goes on): a cycle faster than the vehicle's top speed or with
accelerations beyond tyre grip (the usual sign of km/h in a `speed_mps` column), a grade steeper than any
public road (`MAX_ROAD_GRADE_FRAC`); after the run, a trace error above `MAX_TRACE_ERROR_FRAC` of the
distance (the vehicle could not follow the cycle). Reported in every summary (not a note: it is the
ordinary state of a cold run): the rolling coefficient at the ambient and whether it is held at its cold floor.
"""

from __future__ import annotations

import math
import numbers
import os

import numpy as np
from numba import njit

from ev_gym.errors import ConfigError
from ev_gym.model.params import GRAVITY_MPS2
from ev_gym.model.units import mps_to_kmh
from ev_gym.model.vehicle import rolling_coeff_of

MAX_DT_S = 10.0                          # driver model (and env) step limit, s
PRESSURE_RANGE_PA = (30e3, 110e3)        # Everest summit ~34 kPa .. Dead Sea shore ~107 kPa
MAX_WIND_MPS = 40.0                      # 144 km/h: hurricane force; nobody drives a cycle in it
MAX_ROAD_GRADE_FRAC = 0.35               # steepest public streets ~35 % (rise/run)
MAX_ACCEL_MPS2 = 0.8 * GRAVITY_MPS2      # beyond tyre grip on a dry road (road cars reach ~0.6-0.8 g)
MAX_TRACE_ERROR_FRAC = 0.05              # shipped cycles, -20..25 degC: <= 1.1 % of the distance


def _scalar(name: str, value, *, optional: bool = False) -> None:
    if value is None and optional:
        return
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        if isinstance(value, np.ndarray) and value.ndim == 0 and np.issubdtype(value.dtype, np.number):
            return
        raise ConfigError(f"{name} = {value!r}: must be a real number (a scalar, not "
                          f"{type(value).__name__})")


def _per_step_kind(name: str, value) -> None:
    if isinstance(value, bool | np.bool_ | str | bytes):
        raise ConfigError(f"{name} = {value!r}: must be a number or a sequence of numbers")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: must be a number or a 1-D sequence of numbers, got {type(value).__name__}") \
            from None
    if arr.ndim > 1:
        raise ConfigError(f"{name}: must be a scalar or 1-D, got shape {arr.shape}")


def check_arguments(cycle, *, ambient_temp_c, initial_soc, initial_battery_temp_c, pressure_pa, wind_speed_mps,
                    aux_power_w, battery_heater_power_w, regen_frac):
    """Raise ConfigError on an argument of the wrong kind or an impossible environment; returns the cycle
    argument with a path (os.PathLike) turned into a str for `ev_gym.cycles.load`."""
    from ev_gym.cycles import Cycle

    if isinstance(cycle, os.PathLike):
        cycle = os.fspath(cycle)
    if not isinstance(cycle, Cycle | str):
        raise ConfigError(f"cycle = {cycle!r}: expected a Cycle, a shipped cycle name or a CSV path")
    _scalar("ambient_temp_c", ambient_temp_c)
    _scalar("initial_soc", initial_soc)
    _scalar("initial_battery_temp_c", initial_battery_temp_c, optional=True)
    _scalar("pressure_pa", pressure_pa)
    _scalar("wind_speed_mps", wind_speed_mps)
    for name, value in (("aux_power_w", aux_power_w), ("battery_heater_power_w", battery_heater_power_w),
                        ("regen_frac", regen_frac)):
        _per_step_kind(name, value)
    if initial_battery_temp_c is not None and not math.isfinite(initial_battery_temp_c):
        raise ConfigError(f"initial_battery_temp_c = {initial_battery_temp_c!r}: must be finite")
    lo, hi = PRESSURE_RANGE_PA
    if not lo <= pressure_pa <= hi:   # also NaN
        raise ConfigError(f"pressure_pa = {pressure_pa!r}: must be within [{lo:g}, {hi:g}] Pa (ambient "
                          "pressure in Pa, not kPa or bar)")
    if not abs(wind_speed_mps) <= MAX_WIND_MPS:
        raise ConfigError(f"wind_speed_mps = {wind_speed_mps!r}: must be finite with |wind| <= {MAX_WIND_MPS:g} m/s")
    return cycle


def vehicle_top_speed_mps(config) -> float:
    """Vehicle speed (m/s) at the motor's maximum speed."""
    return config.motor.speed_max_radps / config.vehicle.overall_ratio * config.vehicle.tyre_radius_m


@njit(cache=True)
def cycle_extremes(speed_mps, grade_rad):
    """One pass over a cycle: (index of the steepest |grade|, index of the top speed, index k of the largest
    |speed[k+1] - speed[k]|) - the first of equal values, as np.argmax."""
    i_grade, j_speed, k_dv = 0, 0, 0
    for i in range(grade_rad.size):
        if abs(grade_rad[i]) > abs(grade_rad[i_grade]):
            i_grade = i
    for j in range(speed_mps.size):
        if speed_mps[j] > speed_mps[j_speed]:
            j_speed = j
    for k in range(speed_mps.size - 1):
        if abs(speed_mps[k + 1] - speed_mps[k]) > abs(speed_mps[k_dv + 1] - speed_mps[k_dv]):
            k_dv = k
    return i_grade, j_speed, k_dv


def cycle_notes(cyc, config) -> list[str]:
    """Errors for a cycle the model cannot run (step > MAX_DT_S, grade >= 90 deg); notes for one it runs but
    that looks wrong (faster than the vehicle, accelerations beyond grip, grade steeper than any road)."""
    if cyc.dt_s > MAX_DT_S:
        raise ConfigError(f"cycle {cyc.name!r}: time step {cyc.dt_s:g} s is above the {MAX_DT_S:g} s the driver "
                          f"model supports; resample it (Cycle.resample(1.0))")
    notes = []
    i, j, k = cycle_extremes(cyc.speed_mps, cyc.grade_rad)
    if abs(cyc.grade_rad[i]) >= math.pi / 2:
        raise ConfigError(f"cycle {cyc.name!r}: grade {cyc.grade_rad[i]!r} rad at t = {cyc.time_s[i]:g} s is "
                          "not a road (|grade| must be < pi/2 rad)")
    if math.tan(abs(cyc.grade_rad[i])) > MAX_ROAD_GRADE_FRAC:
        notes.append(f"cycle {cyc.name!r}: grade {100 * math.tan(cyc.grade_rad[i]):.0f} % at t = "
                     f"{cyc.time_s[i]:g} s is steeper than any public road ({100 * MAX_ROAD_GRADE_FRAC:.0f} %)")
    top = vehicle_top_speed_mps(config)
    if cyc.speed_mps[j] > top:
        notes.append(f"cycle {cyc.name!r}: speed {cyc.speed_mps[j]:.1f} m/s at t = {cyc.time_s[j]:g} s is above "
                     f"the vehicle's top speed {top:.1f} m/s ({mps_to_kmh(top):.0f} km/h); the trace cannot be "
                     "followed (is the speed column in km/h? name it speed_kmh)")
    accel_k = abs(float(cyc.speed_mps[k + 1] - cyc.speed_mps[k])) / cyc.dt_s
    if accel_k > MAX_ACCEL_MPS2:
        notes.append(f"cycle {cyc.name!r}: acceleration {accel_k:.1f} m/s^2 at t = {cyc.time_s[k]:g} s is beyond "
                     f"tyre grip ({MAX_ACCEL_MPS2:.1f} m/s^2); speed in the wrong unit or time in the wrong unit?")
    return notes


def rolling_clamp(config, ambient_temp_c: float) -> dict:
    """The rolling coefficient's documented clamp, reported in every summary: `rolling_coeff` (the f used at
    this ambient) and `rolling_coeff_held` (True when the ambient is below `vehicle.rolling_cold_floor_temp_c`
    and f is held at its floor value there: no measured trip is colder, nothing is extrapolated)."""
    v = config.vehicle
    held = bool(v.rolling_cold_slope_per_k > 0.0 and ambient_temp_c < v.rolling_cold_floor_temp_c)
    return {"rolling_coeff": rolling_coeff_of(v, ambient_temp_c), "rolling_coeff_held": held}


def trace_notes(summary: dict) -> list[str]:
    """A note when the driven speed missed the cycle by more than MAX_TRACE_ERROR_FRAC of the distance."""
    err = summary.get("trace_error_frac", 0.0)
    if not err > MAX_TRACE_ERROR_FRAC:
        return []
    return [f"cycle {summary['cycle']!r}: the vehicle missed the speed trace by {100 * err:.0f} % of the distance "
            f"(speed RMSE {summary.get('speed_rmse_kmh', float('nan')):.1f} km/h): the cycle asks more than the "
            "powertrain delivers, or its speed is in the wrong unit; results are not those of the cycle"]
