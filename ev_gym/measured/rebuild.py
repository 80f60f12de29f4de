"""Rebuilding a partly missing channel from the others, so that a trip is not lost for one channel.

Which channels and how (each rebuild is a `Repair` naming the rows and the method):
- `soc`: coulomb counting from the measured battery current (A, + discharge), anchored at the measured SOC
  next to each gap: `soc(t) = soc(t_a) - (Q(t) - Q(t_a)) / C` with `Q` the integrated current (Ah,
  trapezoid rule). A gap with measured SOC on both sides is anchored at both (the drift is spread linearly
  over the gap). The capacity `C` (Ah) is fitted to the rows with SOC (least squares of SOC on `Q`) when
  their SOC spans at least `Limits.min_soc_span_for_capacity`, else `Limits.nominal_capacity_ah`. On the
  shipped TUM trips, SOC masked after the first 40 % and rebuilt this way is within 0.0011 of the measured
  SOC (its resolution is 0.001); tests/test_faults_nothing_lost.py.
- `heater_power_w`: heater voltage x heater current (`heater_voltage_v`, `heater_current_a`) where both are
  measured (TUM winter trips: mean within 1 % of the CAN heater power).
- `ambient_temp_c`, `battery_temp_c`, `battery_temp_max_c`: gaps up to `Limits.max_slow_gap_s` (900 s) by
  linear interpolation in time (nearest value at the trip ends): these change by a few kelvin over a trip
  (TUM: ~1 K per 10 min). A longer ambient gap is an error naming the channel; a longer battery-temperature
  gap drops that optional channel (repair), as before.
Speed, battery current and battery voltage cannot be rebuilt from the other channels: gaps in them remain
interpolated (short) or an error naming the channel (long).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ev_gym.errors import DataError
from ev_gym.measured.repairs import Repair, runs

SECONDS_PER_HOUR = 3600.0


def _source_rows(src: np.ndarray, spans) -> tuple[tuple[int, int], ...]:
    return tuple((int(src[a]), int(src[b - 1]) + 1) for a, b in spans)


def charge_ah(time_s: np.ndarray, current_a: np.ndarray) -> np.ndarray:
    """Cumulative discharged charge (Ah) from the first sample, trapezoid rule; NaN current is interpolated
    in time for the integral only."""
    i = np.asarray(current_a, dtype=float).copy()
    bad = ~np.isfinite(i)
    if bad.all():
        raise ValueError("no finite current")
    if bad.any():
        i[bad] = np.interp(time_s[bad], time_s[~bad], i[~bad])
    steps = 0.5 * (i[1:] + i[:-1]) * np.diff(time_s)
    return np.concatenate(([0.0], np.cumsum(steps))) / SECONDS_PER_HOUR


def fitted_capacity_ah(soc: np.ndarray, q_ah: np.ndarray, *, min_span: float, nominal_ah: float) -> tuple[float, str]:
    """Capacity (Ah) from the rows with SOC: least-squares slope of SOC on discharged charge; the nominal
    capacity when the SOC span is below `min_span` or the fit is not a positive capacity. Returns
    (capacity_ah, how it was obtained)."""
    ok = np.isfinite(soc)
    if ok.sum() >= 2 and np.ptp(soc[ok]) >= min_span:
        slope = np.polyfit(q_ah[ok], soc[ok], 1)[0]
        if slope < 0:
            return float(-1.0 / slope), f"fitted to the {int(ok.sum())} rows with SOC"
    return float(nominal_ah), (f"nominal (SOC span of the measured rows below {min_span:.0%})")


def rebuild_soc(df: pd.DataFrame, file: str, lim, repairs: list[Repair]) -> pd.DataFrame:
    """Fill every NaN run of `soc` (interior or at the ends, any length) by anchored coulomb counting."""
    soc = df["soc"].to_numpy(dtype=float, copy=True)
    nan = ~np.isfinite(soc)
    if not nan.any():
        return df
    if nan.all():
        raise DataError("SOC has no measured value to anchor coulomb counting", file=file, column="soc")
    t = df["time_s"].to_numpy(dtype=float)
    try:
        q = charge_ah(t, df["battery_current_a"].to_numpy())
    except ValueError:
        raise DataError("SOC is missing and cannot be rebuilt: the battery current has no finite value",
                        file=file, column="battery_current_a") from None
    cap, how = fitted_capacity_ah(soc, q, min_span=lim.min_soc_span_for_capacity, nominal_ah=lim.nominal_capacity_ah)
    spans = runs(nan)
    for a, b in spans:
        seg = slice(a, b)
        if a > 0:
            est = soc[a - 1] - (q[seg] - q[a - 1]) / cap
            if b < soc.size:   # anchored at both ends: spread the drift linearly over the gap
                miss = soc[b] - (soc[a - 1] - (q[b] - q[a - 1]) / cap)
                est = est + miss * (t[seg] - t[a - 1]) / (t[b] - t[a - 1])
        else:
            est = soc[b] + (q[b] - q[seg]) / cap
        soc[seg] = est
    df = df.copy()
    df["soc"] = soc
    src = df["source_row"].to_numpy()
    repairs.append(Repair(column="soc", rows=_source_rows(src, spans),
                          action=f"SOC rebuilt by coulomb counting from battery_current_a (capacity {cap:.1f} Ah, "
                                 f"{how}), anchored at the measured SOC beside each gap"))
    return df


def rebuild_heater_power(df: pd.DataFrame, repairs: list[Repair]) -> pd.DataFrame:
    """Fill NaN heater power (W) with heater voltage x current where both are measured."""
    if not {"heater_power_w", "heater_voltage_v", "heater_current_a"} <= set(df.columns):
        return df
    hp = df["heater_power_w"].to_numpy(dtype=float, copy=True)
    vi = df["heater_voltage_v"].to_numpy(dtype=float) * df["heater_current_a"].to_numpy(dtype=float)
    fill = ~np.isfinite(hp) & np.isfinite(vi)
    if not fill.any():
        return df
    hp[fill] = vi[fill]
    df = df.copy()
    df["heater_power_w"] = hp
    repairs.append(Repair(column="heater_power_w", rows=_source_rows(df["source_row"].to_numpy(), runs(fill)),
                          action="heater power rebuilt as heater_voltage_v x heater_current_a"))
    return df


SLOW_CHANNELS = ("ambient_temp_c", "battery_temp_c", "battery_temp_max_c")


def rebuild_slow(df: pd.DataFrame, file: str, lim, repairs: list[Repair]) -> pd.DataFrame:
    """Fill NaN runs of the slowly varying temperatures (ambient, battery) up to `lim.max_slow_gap_s` long by
    linear interpolation in time (nearest value at the trip ends). A longer gap in the ambient temperature
    is an error naming it; in a battery temperature it is left to the NaN policy (channel dropped)."""
    t = df["time_s"].to_numpy(dtype=float)
    src = df["source_row"].to_numpy()
    for col in (c for c in SLOW_CHANNELS if c in df.columns):
        v = df[col].to_numpy(dtype=float, copy=True)
        nan = ~np.isfinite(v)
        if not nan.any() or nan.all():
            continue   # all NaN: the required-channel check names it / the optional channel is dropped
        spans = runs(nan)
        long = [(a, b) for a, b in spans if t[min(b, t.size - 1)] - t[max(a - 1, 0)] > lim.max_slow_gap_s]
        if long and col == "ambient_temp_c":
            raise DataError(f"ambient temperature missing for more than {lim.max_slow_gap_s:g} s at rows "
                            f"{list(_source_rows(src, long))[:3]}: too long to interpolate", file=file, column=col)
        if long:
            continue
        v[nan] = np.interp(t[nan], t[~nan], v[~nan])
        df = df.copy()
        df[col] = v
        repairs.append(Repair(column=col, rows=_source_rows(src, spans),
                              action=f"interpolated in time (slowly varying; gaps up to {lim.max_slow_gap_s:g} s, "
                                     "nearest value at the trip ends)"))
    return df


def rebuild_channels(df: pd.DataFrame, file: str, lim, repairs: list[Repair]) -> pd.DataFrame:
    """All rebuilds above, on a native-rate frame with a `source_row` column (time already checked)."""
    df = rebuild_soc(df, file, lim, repairs)
    df = rebuild_heater_power(df, repairs)
    return rebuild_slow(df, file, lim, repairs)
