"""Repair of a measured trip at its native rate (checks, trims, interpolation, rebuilds). Nothing is dropped silently:
every change is a `Repair` (which rows, what was done); what cannot be repaired is a `DataError`.

Policy (defaults in `Limits`):
- time NaN or going backwards -> error; repeated timestamps -> later duplicates removed (repair);
- a time gap > `max_gap_s` -> error; smaller gaps are bridged by resampling (repair, reported);
- NaN runs: at the start/end of the trip the rows are trimmed (repair; error if more than
  `max_trim_frac` of the trip); inside the trip, runs up to `max_nan_run_s` are linearly
  interpolated (repair); longer runs -> error for a required channel, the channel is dropped for an
  optional one (repair); an all-NaN optional channel is dropped (repair);
- interpolated segments (a logger dropout the source file filled by straight lines: speed, battery current
  and voltage all exactly linear for >= `max_interpolated_s`) are not measurements: the trip is cut to its
  longest part without such a segment (repair; error if that removes more than `max_trim_frac`);
- impossible values -> error: SOC outside 0..1, speed < -`max_negative_speed_mps`, voltage <= 0,
  temperatures outside `temp_range_c`; small negative speed / heater / A/C power -> clipped to 0 (repair).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ev_gym.errors import DataError
from ev_gym.measured.columns import REQUIRED
from ev_gym.measured.repairs import POWER_COLUMNS, TEMP_COLUMNS, Limits, Repair, runs


def _err(msg, file, column, rows, value=None):
    r = rows[:3]
    return DataError(f"{msg} at rows {r}{' ...' if len(rows) > 3 else ''}", file=file, column=column,
                     value=value)


def _check_time(df, file, repairs):
    t = df["time_s"].to_numpy()
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise _err("time is NaN/inf", file, "time_s", runs(~np.isfinite(t)))
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        raise _err("time goes backwards", file, "time_s", [(int(i) + 1, int(i) + 2) for i in back],
                   value=float(t[back[0] + 1]))
    dup = np.concatenate(([False], dt == 0))
    if dup.any():
        repairs.append(Repair(column="time_s", rows=tuple(runs(dup)),
                              action="removed rows repeating the previous timestamp"))
        df = df.loc[~dup]
    return df.reset_index(drop=True)


def repair_trip(df: pd.DataFrame, *, file: str, limits: Limits | None = None):
    """Canonical native-rate frame -> (repaired frame, list[Repair]). Raises DataError.

    The returned frame keeps a column `source_row` (row of the input) so repairs can be traced."""
    lim = limits or Limits()
    repairs: list[Repair] = []
    df = df.copy()
    df.insert(0, "source_row", np.arange(len(df)))
    if len(df) < 2:
        raise DataError(f"trip has {len(df)} rows; need at least 2", file=file)
    df = _check_time(df, file, repairs)
    t = df["time_s"].to_numpy()
    src = df["source_row"].to_numpy()
    step_s = float(np.median(np.diff(t)))

    gaps = np.flatnonzero(np.diff(t) > lim.max_gap_s)
    if gaps.size:
        raise _err(f"time gap > {lim.max_gap_s} s", file, "time_s",
                   [(int(src[i]), int(src[i + 1])) for i in gaps], value=float(np.diff(t)[gaps[0]]))
    small = np.flatnonzero(np.diff(t) > 1.5 * step_s)
    if small.size:
        repairs.append(Repair(column="time_s", rows=tuple((int(src[i]), int(src[i + 1]) + 1) for i in small),
                              action=f"time gap(s) up to {np.diff(t)[small].max():.2f} s bridged by "
                                     "resampling (interpolation)"))

    # Channels the others can rebuild (SOC by coulomb counting, ...): rebuilt, not trimmed or refused.
    from ev_gym.measured.rebuild import rebuild_channels

    df = rebuild_channels(df, file, lim, repairs)
    # NaN at the ends of required channels: trim.
    finite_req = np.all(np.isfinite(df[list(REQUIRED)].to_numpy()), axis=1)
    if not finite_req.any():
        worst = max(REQUIRED, key=lambda c: int((~np.isfinite(df[c].to_numpy())).sum()))
        raise DataError("no row has all required channels finite; the trip cannot be replayed", file=file,
                        column=worst)
    first, last = int(np.argmax(finite_req)), len(df) - int(np.argmax(finite_req[::-1]))
    n_trim = first + (len(df) - last)
    if n_trim:
        cols = [c for c in REQUIRED if not np.isfinite(df[c].to_numpy()[:first]).all()
                or not np.isfinite(df[c].to_numpy()[last:]).all()]
        if n_trim > lim.max_trim_frac * len(df):
            raise DataError(f"{n_trim} of {len(df)} rows at the trip ends lack required channel(s) {cols}, which "
                            "the other channels cannot rebuild; the trip cannot be replayed", file=file,
                            column=",".join(cols))
        rows = tuple(r for r in ((int(src[0]), int(src[first - 1]) + 1) if first else None,
                                 (int(src[last]), int(src[-1]) + 1) if last < len(df) else None) if r)
        repairs.append(Repair(column=",".join(cols), rows=rows,
                              action="trimmed rows at trip start/end where a required channel is NaN"))
        df = df.iloc[first:last].reset_index(drop=True)
        t, src = df["time_s"].to_numpy(), df["source_row"].to_numpy()

    # Interior NaN runs and all-NaN optional channels.
    for col in [c for c in df.columns if c not in ("source_row", "time_s")]:
        v = df[col].to_numpy(dtype=float, copy=True)
        nan = ~np.isfinite(v)
        if not nan.any():
            continue
        if nan.all() or col not in REQUIRED and nan.mean() > lim.max_trim_frac:
            if col in REQUIRED:
                raise DataError("required channel is all NaN", file=file, column=col)
            repairs.append(Repair(column=col, rows=((int(src[0]), int(src[-1]) + 1),),
                                  action=f"optional channel dropped: {nan.mean():.0%} NaN"))
            df = df.drop(columns=col)
            continue
        rr = runs(nan)
        long = [(a, b) for a, b in rr if t[min(b, len(t) - 1)] - t[max(a - 1, 0)] > lim.max_nan_run_s]
        if long:
            if col in REQUIRED:
                raise _err(f"NaN run longer than {lim.max_nan_run_s} s in a required channel", file, col,
                           [(int(src[a]), int(src[b - 1]) + 1) for a, b in long])
            repairs.append(Repair(column=col, rows=tuple((int(src[a]), int(src[b - 1]) + 1) for a, b in long),
                                  action=f"optional channel dropped: NaN run > {lim.max_nan_run_s} s"))
            df = df.drop(columns=col)
            continue
        ok = ~nan
        v[nan] = np.interp(t[nan], t[ok], v[ok])
        df[col] = v
        repairs.append(Repair(column=col, rows=tuple((int(src[a]), int(src[b - 1]) + 1) for a, b in rr),
                              action="NaN filled by linear interpolation in time (edge: nearest value)"))

    df = _cut_interpolated(df, file, lim, repairs)
    _check_values(df, file, lim, repairs, df["source_row"].to_numpy())
    return df, repairs


LINEAR_CHANNELS = ("speed_mps", "battery_current_a", "battery_voltage_v")


def interpolated_runs(df: pd.DataFrame, min_s: float) -> list[tuple[int, int]]:
    """[start, stop) row ranges of at least `min_s` where speed, current and voltage all lie on straight
    lines (|second difference| <= 1e-3 max(|x|, 1), which admits the file's rounding) and each of them
    changes over the run (a standstill is not a ramp): linear fill, not data."""
    x = df[list(LINEAR_CHANNELS)].to_numpy(dtype=float)
    t = df["time_s"].to_numpy(dtype=float)
    if len(x) < 3:
        return []
    d2 = np.abs(np.diff(x, 2, axis=0))
    straight = np.all(d2 <= 1e-3 * np.maximum(np.abs(x[1:-1]), 1.0), axis=1)
    out = []
    for a, b in runs(straight):
        lo, hi = a, b + 2                      # second difference i spans rows i..i+2
        if t[hi - 1] - t[lo] >= min_s and np.all(np.abs(x[hi - 1] - x[lo]) > 0):
            out.append((lo, hi))
    return out


def _cut_interpolated(df, file, lim, repairs):
    bad = interpolated_runs(df, lim.max_interpolated_s)
    if not bad:
        return df
    src = df["source_row"].to_numpy()
    edges = [0, *[e for a, b in bad for e in (a, b)], len(df)]
    keep = max(((edges[i], edges[i + 1]) for i in range(0, len(edges), 2)), key=lambda r: r[1] - r[0])
    removed = len(df) - (keep[1] - keep[0])
    if removed > lim.max_trim_frac * len(df):
        raise _err(f"linearly interpolated segment(s) (>= {lim.max_interpolated_s} s, speed, current and voltage "
                   f"on straight lines) would remove {removed} of {len(df)} rows", file, ",".join(LINEAR_CHANNELS),
                   [(int(src[a]), int(src[b - 1]) + 1) for a, b in bad])
    cut = tuple(r for r in ((int(src[0]), int(src[keep[0] - 1]) + 1) if keep[0] else None,
                            (int(src[keep[1]]), int(src[-1]) + 1) if keep[1] < len(df) else None) if r)
    spans = ", ".join(f"{int(src[a])}-{int(src[b - 1]) + 1}" for a, b in bad)
    repairs.append(Repair(column=",".join(LINEAR_CHANNELS), rows=cut,
                          action=f"trip cut to its longest part without linearly interpolated segments "
                                 f"(rows {spans}: logger dropout filled with straight lines in the source)"))
    return df.iloc[keep[0]:keep[1]].reset_index(drop=True)


def _check_values(df, file, lim, repairs, src):
    v = df["soc"].to_numpy()
    bad = (v < 0.0) | (v > 1.0)
    if bad.any():
        raise _err("SOC outside 0..1 (0..100 %)", file, "soc", [(int(src[a]), int(src[b - 1]) + 1)
                                                                for a, b in runs(bad)], float(v[bad][0]))
    v = df["speed_mps"].to_numpy()
    if (v < -lim.max_negative_speed_mps).any():
        bad = v < -lim.max_negative_speed_mps
        raise _err("speed < 0", file, "speed_mps", [(int(src[a]), int(src[b - 1]) + 1)
                                                   for a, b in runs(bad)], float(v[bad][0]))
    if (v < 0).any():
        repairs.append(Repair(column="speed_mps", rows=tuple((int(src[a]), int(src[b - 1]) + 1)
                                                            for a, b in runs(v < 0)),
                              action=f"small negative speed (>= -{lim.max_negative_speed_mps} m/s) set to 0"))
        df["speed_mps"] = np.maximum(v, 0.0)
    v = df["battery_voltage_v"].to_numpy()
    bad = (v < lim.voltage_range_v[0]) | (v > lim.voltage_range_v[1])
    if bad.any():
        raise _err(f"battery voltage outside {lim.voltage_range_v} V", file, "battery_voltage_v",
                   [(int(src[a]), int(src[b - 1]) + 1) for a, b in runs(bad)], float(v[bad][0]))
    v = df["battery_current_a"].to_numpy()
    bad = np.abs(v) > lim.current_abs_max_a
    if bad.any():
        raise _err(f"|battery current| > {lim.current_abs_max_a} A", file, "battery_current_a",
                   [(int(src[a]), int(src[b - 1]) + 1) for a, b in runs(bad)], float(v[bad][0]))
    for col in TEMP_COLUMNS:
        if col in df:
            v = df[col].to_numpy()
            bad = (v < lim.temp_range_c[0]) | (v > lim.temp_range_c[1])
            if bad.any():
                raise _err(f"temperature outside {lim.temp_range_c} degC", file, col,
                           [(int(src[a]), int(src[b - 1]) + 1) for a, b in runs(bad)], float(v[bad][0]))
    for col in POWER_COLUMNS:
        if col in df:
            v = df[col].to_numpy()
            bad = v < -lim.max_negative_power_w
            if bad.any():
                raise _err("negative HVAC power", file, col, [(int(src[a]), int(src[b - 1]) + 1)
                                                              for a, b in runs(bad)], float(v[bad][0]))
            if (v < 0).any():
                repairs.append(Repair(column=col, rows=tuple((int(src[a]), int(src[b - 1]) + 1)
                                                            for a, b in runs(v < 0)),
                                      action="small negative power reading set to 0"))
                df[col] = np.maximum(v, 0.0)
