"""Road grade from an elevation trace, or from a longitudinal accelerometer, sampled in time.

Method (`grade_from_elevation`):
1. travelled distance ``s`` = trapezoidal integral of speed over time (m);
2. elevation is put on a uniform distance grid (step ``min(1 m, window_m / 10)``); samples recorded
   at standstill (same ``s``) are averaged into one point, so stops cannot create a vertical step;
3. the gridded elevation is smoothed with a centred moving average ``window_m`` wide in DISTANCE
   (the window shrinks symmetrically at the ends, so a straight ramp stays exact);
4. grade = d(elevation)/d(distance) on the grid (central differences), read back at each sample's
   ``s``. The derivative never divides by a per-sample distance, so it stays finite at standstill;
5. ``|grade_frac|`` is clamped to ``max_grade_frac`` and the clamped samples are counted.

Sign: positive uphill. ``grade_frac`` is rise/run (tan of the road angle); ``grade_rad`` = atan of it.
Choose ``window_m`` from the resolution of the elevation source: ~100 m for a good DEM/barometer,
much longer for coarse fixes (the TUM i3 trips hold 1 m fixes every ~300 s interpolated in time).

Method (`grade_from_accelerometer`), for a car-fixed longitudinal accelerometer, which reads
``a_meas = dv/dt + g sin(theta)`` (theta the road angle):
1. ``dv/dt`` = central differences of speed in time (``np.gradient``);
2. ``sin_raw = (a_meas - dv/dt) / g``, smoothed with a centred moving average ``smooth_s`` wide in TIME
   (shrinking symmetrically at the ends) to suppress pitch oscillation and differentiation noise;
3. a constant bias (sensor mounting pitch, offset) is removed so that the integral of
   ``sin(theta) ds`` over the trip equals ``elevation_change_m`` (end minus start, e.g. from coarse
   elevation fixes, which are good enough for the net change). Without it no bias is removed;
4. ``|tan(theta)|`` is clamped to ``max_grade_frac`` and the clamped samples are counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ev_gym.errors import DataError
from ev_gym.model.params import GRAVITY_MPS2

DEFAULT_WINDOW_M = 100.0
DEFAULT_MAX_GRADE_FRAC = 0.15  # 15 %: steeper than nearly all public roads a car trip would use
DEFAULT_ACCEL_SMOOTH_S = 5.0   # centred moving average on the accelerometer grade, s


@dataclass(frozen=True, slots=True, kw_only=True)
class GradeResult:
    """Per-sample grade and what was done to obtain it."""

    grade_rad: np.ndarray  # road angle, rad, positive uphill, after clamping
    grade_frac: np.ndarray  # rise/run, positive uphill, after clamping
    distance_m: np.ndarray  # travelled distance at each sample, m
    elevation_smooth_m: np.ndarray  # smoothed elevation at each sample, m
    n_clamped: int  # samples whose |grade_frac| exceeded max_grade_frac
    window_m: float  # smoothing window, m of travelled distance
    max_grade_frac: float  # clamp limit, rise/run


def distance_from_speed(time_s: np.ndarray, speed_mps: np.ndarray) -> np.ndarray:
    """Cumulative travelled distance (m) at each sample, trapezoidal rule, starting at 0."""
    step_m = 0.5 * (speed_mps[1:] + speed_mps[:-1]) * np.diff(time_s)
    return np.concatenate(([0.0], np.cumsum(step_m)))


def _centred_mean(values: np.ndarray, half_width_n: int) -> np.ndarray:
    """Centred moving average of +-half_width_n points; shrinks symmetrically at the ends."""
    n = values.size
    idx = np.arange(n)
    half = np.minimum(half_width_n, np.minimum(idx, n - 1 - idx))
    csum = np.concatenate(([0.0], np.cumsum(values)))
    return (csum[idx + half + 1] - csum[idx - half]) / (2 * half + 1)


def _check(name: str, arr: np.ndarray, n: int) -> None:
    if arr.ndim != 1 or arr.size != n:
        raise DataError(f"expected a 1-D array of length {n}, got shape {arr.shape}", column=name)
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise DataError(f"non-finite value at index {bad[0]}", column=name, value=float(arr[bad[0]]))


def _check_motion(time_s: np.ndarray, speed_mps: np.ndarray) -> None:
    """Time strictly increasing and speed non-negative, else a DataError naming index and value."""
    step = np.diff(time_s)
    if np.any(step <= 0.0):
        i = int(np.flatnonzero(step <= 0.0)[0]) + 1
        raise DataError(f"time not strictly increasing at index {i}", column="time_s", value=float(time_s[i]))
    if np.any(speed_mps < 0.0):
        i = int(np.flatnonzero(speed_mps < 0.0)[0])
        raise DataError(f"negative speed at index {i}", column="speed_mps", value=float(speed_mps[i]))


def grade_from_elevation(time_s, speed_mps, elevation_m, window_m: float = DEFAULT_WINDOW_M,
                         max_grade_frac: float = DEFAULT_MAX_GRADE_FRAC) -> GradeResult:
    """Road grade (rad, positive uphill) from elevation (m) sampled with speed (m/s) at time_s (s)."""
    time_s = np.asarray(time_s, dtype=float)
    speed_mps = np.asarray(speed_mps, dtype=float)
    elevation_m = np.asarray(elevation_m, dtype=float)
    n = time_s.size
    for col, arr in (("time_s", time_s), ("speed_mps", speed_mps), ("elevation_m", elevation_m)):
        _check(col, arr, n)
    if not window_m > 0.0 or not max_grade_frac > 0.0:
        raise ValueError(f"window_m and max_grade_frac must be > 0, got {window_m}, {max_grade_frac}")
    _check_motion(time_s, speed_mps)

    distance_m = distance_from_speed(time_s, speed_mps) if n else np.zeros(0)
    step_m = min(1.0, window_m / 10.0)
    total_m = float(distance_m[-1]) if n else 0.0
    if total_m < step_m:  # never moved: no distance to take a slope over
        zeros = np.zeros(n)
        return GradeResult(grade_rad=zeros, grade_frac=zeros.copy(), distance_m=distance_m,
                           elevation_smooth_m=elevation_m.copy(), n_clamped=0, window_m=window_m,
                           max_grade_frac=max_grade_frac)

    # One elevation per distinct distance (mean over a standstill), then a uniform distance grid.
    s_unique, inverse = np.unique(distance_m, return_inverse=True)
    elev_unique = np.bincount(inverse, weights=elevation_m) / np.bincount(inverse)
    grid_m = np.linspace(0.0, total_m, int(np.ceil(total_m / step_m)) + 1)
    elev_grid = np.interp(grid_m, s_unique, elev_unique)
    half_n = max(1, int(round(0.5 * window_m / (grid_m[1] - grid_m[0]))))
    elev_smooth_grid = _centred_mean(elev_grid, half_n)
    grade_grid = np.gradient(elev_smooth_grid, grid_m)

    raw_frac = np.interp(distance_m, grid_m, grade_grid)
    clamped = np.abs(raw_frac) > max_grade_frac
    grade_frac = np.clip(raw_frac, -max_grade_frac, max_grade_frac)
    return GradeResult(grade_rad=np.arctan(grade_frac), grade_frac=grade_frac, distance_m=distance_m,
                       elevation_smooth_m=np.interp(distance_m, grid_m, elev_smooth_grid),
                       n_clamped=int(clamped.sum()), window_m=window_m, max_grade_frac=max_grade_frac)


@dataclass(frozen=True, slots=True, kw_only=True)
class AccelGradeResult:
    """Per-sample grade from a longitudinal accelerometer and what was done to obtain it."""

    grade_rad: np.ndarray  # road angle, rad, positive uphill, after bias removal and clamping
    grade_frac: np.ndarray  # rise/run (tan of the angle), after clamping
    distance_m: np.ndarray  # travelled distance at each sample, m
    elevation_m: np.ndarray  # integral of sin(grade) ds from the first sample, m (relative)
    bias_mps2: float  # constant removed from a_meas - dv/dt, m/s^2 (0 without elevation_change_m)
    elevation_change_m: float | None  # target net rise start -> end used for the bias, m
    accel_corr: float  # correlation of a_meas with dv/dt (a sanity figure; ~1 for a good channel)
    n_clamped: int  # samples whose |grade_frac| exceeded max_grade_frac
    smooth_s: float  # moving-average width, s
    max_grade_frac: float  # clamp limit, rise/run


def grade_from_accelerometer(time_s, speed_mps, accel_mps2, *, elevation_change_m: float | None = None,
                             smooth_s: float = DEFAULT_ACCEL_SMOOTH_S,
                             max_grade_frac: float = DEFAULT_MAX_GRADE_FRAC) -> AccelGradeResult:
    """Road grade (rad, positive uphill) from a longitudinal accelerometer `accel_mps2` (m/s^2, reading
    dv/dt + g sin(grade)) with speed (m/s) at time_s (s, strictly increasing, uniform step).
    `elevation_change_m`: net rise over the trip (m) used to remove a constant sensor bias."""
    time_s = np.asarray(time_s, dtype=float)
    speed_mps = np.asarray(speed_mps, dtype=float)
    accel_mps2 = np.asarray(accel_mps2, dtype=float)
    n = time_s.size
    for col, arr in (("time_s", time_s), ("speed_mps", speed_mps), ("accel_mps2", accel_mps2)):
        _check(col, arr, n)
    if not smooth_s > 0.0 or not max_grade_frac > 0.0:
        raise ValueError(f"smooth_s and max_grade_frac must be > 0, got {smooth_s}, {max_grade_frac}")
    if n < 3:
        raise DataError(f"need at least 3 samples, got {n}", column="time_s")
    _check_motion(time_s, speed_mps)
    step = np.diff(time_s)
    if np.ptp(step) > 1e-6 * np.mean(step):
        raise DataError("time step not uniform (resample first)", column="time_s", value=float(np.ptp(step)))

    dt_s = float(np.mean(step))
    dvdt = np.gradient(speed_mps, time_s)
    sin_raw = _centred_mean((accel_mps2 - dvdt) / GRAVITY_MPS2, max(0, int(round(0.5 * smooth_s / dt_s))))
    distance_m = distance_from_speed(time_s, speed_mps)
    step_m = np.diff(distance_m)
    bias = 0.0
    if elevation_change_m is not None:
        if not np.isfinite(elevation_change_m):
            raise DataError("elevation change is not finite", column="elevation_m", value=elevation_change_m)
        total = float(step_m.sum())
        if total > 0.0:  # trapezoidal rise over each step, as the simulator takes the mid-step grade
            bias = (float(0.5 * (sin_raw[:-1] + sin_raw[1:]) @ step_m) - float(elevation_change_m)) / total
    sin_g = sin_raw - bias
    max_sin = max_grade_frac / np.sqrt(1.0 + max_grade_frac**2)
    clamped = np.abs(sin_g) > max_sin
    sin_g = np.clip(sin_g, -max_sin, max_sin)
    grade_rad = np.arcsin(sin_g)
    corr = float(np.corrcoef(accel_mps2, dvdt)[0, 1]) if np.std(accel_mps2) > 0 and np.std(dvdt) > 0 else 0.0
    return AccelGradeResult(grade_rad=grade_rad, grade_frac=np.tan(grade_rad), distance_m=distance_m,
                            elevation_m=np.concatenate(([0.0], np.cumsum(0.5 * (sin_g[:-1] + sin_g[1:]) * step_m))),
                            bias_mps2=float(bias * GRAVITY_MPS2),
                            elevation_change_m=None if elevation_change_m is None else float(elevation_change_m),
                            accel_corr=corr, n_clamped=int(clamped.sum()), smooth_s=float(smooth_s),
                            max_grade_frac=float(max_grade_frac))
