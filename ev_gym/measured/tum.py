"""Reader for the TUM BMW i3 trips (Steinstraeter et al., IEEE DataPort 2020, doi:10.21227/6jr9-5235).

Raw files: ';'-separated, latin-1, 10 Hz, headers that vary slightly between files; battery current
is NEGATIVE on discharge in the file and is flipped here (positive = discharge, CONTRACTS.md).
"""

from __future__ import annotations

import re
import zlib
from pathlib import Path

import numpy as np
import pandas as pd

from ev_gym.errors import DataError
from ev_gym.measured.columns import to_canonical

TUM_CURRENT_SIGN = -1.0   # file: negative on discharge -> ev_gym: positive on discharge


def read_tum_raw(path: str | Path) -> pd.DataFrame:
    """One raw TUM trip file (.csv or .csv.gz) -> DataFrame of canonical SI columns at 10 Hz.

    Columns: time_s, speed_mps, battery_current_a (A, + discharge), battery_voltage_v, soc (0..1),
    ambient_temp_c, elevation_m, battery_temp_c, heater_power_w, aircon_power_w (W) and extras.
    No rows are changed or dropped here; validation/repair is `ev_gym.measured.trip_repair`.
    """
    path = Path(path)
    try:
        raw = pd.read_csv(path, sep=";", encoding="latin-1", low_memory=False)
    except (OSError, EOFError, zlib.error, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read TUM trip: {exc}", file=str(path)) from None
    return to_canonical(raw, file=str(path), current_sign=TUM_CURRENT_SIGN)


def _extra_mass_kg(note: str) -> float:
    """'+70 kg', "Fast Charging, '+70 kg", '+70kg' -> 70.0; no note -> 0.0 (kg)."""
    hit = re.search(r"\+\s*(\d+(?:\.\d+)?)\s*kg", str(note))
    return float(hit.group(1)) if hit else 0.0


def read_overview(path: str | Path) -> pd.DataFrame:
    """overview.csv -> one row per trip (index 'trip') with SI column names:
    date, route, weather, battery_temp_start_c, battery_temp_end_c, soc_start, soc_end,
    ambient_temp_c, cabin_setpoint_c, distance_m, duration_s, fan, note, extra_mass_kg, season."""
    path = Path(path)
    raw = None
    for enc in ("utf-8", "latin-1"):
        try:
            raw = pd.read_csv(path, encoding=enc)
            break
        except UnicodeDecodeError:
            continue
    if raw is None:
        raise DataError("cannot decode overview", file=str(path))
    cols = list(raw.columns)
    if len(cols) < 14:
        raise DataError(f"overview has {len(cols)} columns, expected 14", file=str(path))
    names = ["trip", "date", "route", "weather", "battery_temp_start_c", "battery_temp_end_c",
             "soc_start", "soc_end", "ambient_temp_c", "cabin_setpoint_c", "distance_km",
             "duration_min", "fan", "note"]
    ov = raw.iloc[:, :14].copy()
    ov.columns = names
    ov["note"] = ov["note"].fillna("").astype(str).str.strip()
    for col in ("battery_temp_start_c", "battery_temp_end_c", "soc_start", "soc_end", "ambient_temp_c",
                "cabin_setpoint_c", "distance_km", "duration_min"):
        values = pd.to_numeric(ov[col], errors="coerce")
        bad = values.isna() & ov[col].notna()
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise DataError(f"non-numeric value in row {i + 2} (trip {ov['trip'].iloc[i]})", file=str(path),
                            column=str(cols[names.index(col)]), value=ov[col].iloc[i])
        ov[col] = values.astype(float)
    ov["distance_m"] = ov.pop("distance_km") * 1000.0
    ov["duration_s"] = ov.pop("duration_min") * 60.0
    ov["extra_mass_kg"] = ov["note"].map(_extra_mass_kg)
    ov["season"] = np.where(ov["trip"].str.startswith("TripB"), "winter", "summer")
    return ov.set_index("trip")
