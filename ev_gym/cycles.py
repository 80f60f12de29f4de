"""Drive cycles: a speed (and grade) trace on a uniform time grid, shipped or read from CSV.

CSV format: header row, comma-separated, one row per sample.
- required: ``time_s`` and ``speed_mps`` (or ``speed_kmh`` instead; converted in ev_gym.model.units);
- optional: ``grade_frac`` (rise/run, positive uphill) or ``elevation_m`` (grade then computed by
  ev_gym.grade over distance). With both, ``grade_frac`` sets the grade and ``elevation_m`` is kept.
Other columns are ignored. Shipped cycles live in the top-level ``cycles/`` folder (see PROVENANCE.md).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ev_gym.errors import ConfigError, DataError
from ev_gym.grade import DEFAULT_WINDOW_M, grade_from_elevation
from ev_gym.model import units
from ev_gym.resources import cycles_dir

CYCLES_DIR = cycles_dir()
MAX_SPEED_MPS = 100.0  # 360 km/h: anything above is taken as a unit mistake
MAX_GRADE_FRAC = 1.0  # 100 % (45 deg): anything above is probably percent
STEP_RTOL = 1e-6  # tolerance on a uniform time step, relative to the first step

# canonical name -> (file in CYCLES_DIR, grade smoothing window in m of distance)
_SHIPPED: dict[str, tuple[str, float]] = {
    "udds": ("udds.csv", DEFAULT_WINDOW_M),
    "hwfet": ("hwfet.csv", DEFAULT_WINDOW_M),
    "us06": ("us06.csv", DEFAULT_WINDOW_M),
    "wltc3b": ("wltc3b.csv", DEFAULT_WINDOW_M),
    "cadc_urban": ("cadc_urban.csv", DEFAULT_WINDOW_M),
    "nedc": ("nedc.csv", DEFAULT_WINDOW_M),
    # elevation here is 1 m fixes every ~300 s interpolated in time: 100 m windows give spurious ~6 %
    # spikes at stops; 1000 m (about the shortest fix spacing) keeps |grade| <= 1.7 %, net rise exact.
    "munich_urban": ("munich_urban.csv", 1000.0),
}
_ALIASES = {"hwy": "hwfet", "la4": "udds", "wltc": "wltc3b", "wltc3": "wltc3b", "wltc_3b": "wltc3b",
            "wltc_class3": "wltc3b", "artemis_urban": "cadc_urban", "cadc": "cadc_urban"}


def _where(i: int, file: str | None) -> str:
    return f"line {i + 2}" if file is not None else f"index {i}"  # +2: header line, 1-based


def _validate(time_s, speed_mps, grade_rad, elevation_m, file: str | None = None,
              speed_col: str = "speed_mps", speed_shown=None) -> None:
    """Raise DataError on shape, finiteness, time-grid and sign problems.

    speed_col/speed_shown: the column name and values (as in the file) used in speed messages.
    """
    speed_shown = speed_mps if speed_shown is None else speed_shown
    cols = {"time_s": time_s, speed_col: speed_mps, "grade_rad": grade_rad}
    if elevation_m is not None:
        cols["elevation_m"] = elevation_m
    n = time_s.size
    for col, arr in cols.items():
        if arr.ndim != 1 or arr.size != n:
            raise DataError(f"expected 1-D length {n} (as time_s), got shape {arr.shape}", file=file,
                            column=col)
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            raise DataError(f"NaN or infinite value at {_where(i, file)}", file=file, column=col,
                            value=float(arr[i]))
    if n < 2:
        raise DataError(f"need at least 2 samples, got {n}", file=file, column="time_s")
    step_s = np.diff(time_s)
    if np.any(step_s <= 0.0):
        i = int(np.flatnonzero(step_s <= 0.0)[0]) + 1
        raise DataError(f"time not strictly increasing at {_where(i, file)}", file=file, column="time_s",
                        value=float(time_s[i]))
    off = np.abs(step_s - step_s[0]) > STEP_RTOL * step_s[0]
    if np.any(off):
        i = int(np.flatnonzero(off)[0]) + 1
        raise DataError(f"non-uniform time step at {_where(i, file)}: {step_s[i - 1]:g} s, expected "
                        f"{step_s[0]:g} s", file=file, column="time_s", value=float(time_s[i]))
    if np.any(speed_mps < 0.0):
        i = int(np.flatnonzero(speed_mps < 0.0)[0])
        raise DataError(f"negative speed at {_where(i, file)}", file=file, column=speed_col,
                        value=float(speed_shown[i]))


@dataclass(frozen=True, slots=True)
class Cycle:
    """A drive cycle on a uniform time grid. Speed >= 0 m/s; grade angle in rad, positive uphill."""

    name: str
    time_s: np.ndarray  # s, strictly increasing, uniform step
    speed_mps: np.ndarray  # m/s, >= 0, finite
    grade_rad: np.ndarray  # road angle, rad, positive uphill (zeros when flat)
    source: str  # provenance
    elevation_m: np.ndarray | None = None  # m, optional, informational

    def __post_init__(self):
        for field in ("time_s", "speed_mps", "grade_rad", "elevation_m"):
            value = getattr(self, field)
            if value is not None:
                arr = np.array(value, dtype=float)  # own copy, then read-only
                arr.setflags(write=False)
                object.__setattr__(self, field, arr)
        _validate(self.time_s, self.speed_mps, self.grade_rad, self.elevation_m)

    @property
    def dt_s(self) -> float:
        """Time step, s."""
        return float(self.time_s[1] - self.time_s[0])

    @property
    def duration_s(self) -> float:
        """Last minus first time, s."""
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def distance_m(self) -> float:
        """Travelled distance, m (trapezoidal integral of speed)."""
        return float(np.trapezoid(self.speed_mps, self.time_s))

    def resample(self, dt_s: float) -> Cycle:
        """The same cycle on a new uniform step dt_s (s), by linear interpolation."""
        if not dt_s > 0.0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        n = int(np.floor(self.duration_s / dt_s * (1.0 + 1e-9))) + 1
        t_s = self.time_s[0] + dt_s * np.arange(n)
        elev = None if self.elevation_m is None else np.interp(t_s, self.time_s, self.elevation_m)
        return dataclasses.replace(
            self, time_s=t_s, speed_mps=np.interp(t_s, self.time_s, self.speed_mps),
            grade_rad=np.interp(t_s, self.time_s, self.grade_rad), elevation_m=elev,
            source=f"{self.source}; resampled to dt_s={dt_s:g} by linear interpolation")


def _float_or_nan(cell: str) -> float:
    """Python's exact (round-trip) decimal parse; NaN for a cell that is not a number (pandas 2's
    `to_numeric` is off by an ulp on some decimals)."""
    try:
        return float(cell)
    except (TypeError, ValueError):
        return float("nan")


def _numeric(frame: pd.DataFrame, col: str, file: str) -> np.ndarray:
    """Column as float; DataError naming the first non-numeric or empty cell."""
    raw = frame[col]
    values = np.fromiter((_float_or_nan(cell) for cell in raw), dtype=float, count=len(raw))
    bad = np.flatnonzero(np.isnan(values))
    if bad.size:
        i = int(bad[0])
        cell = raw.iloc[i]
        what = "empty or NaN cell" if pd.isna(cell) or str(cell).strip().lower() in ("", "nan") \
            else "non-numeric cell"
        raise DataError(f"{what} at {_where(i, file)}", file=file, column=col, value=cell)
    return values


def from_csv(path, name: str | None = None, grade_window_m: float = DEFAULT_WINDOW_M,
             source: str | None = None) -> Cycle:
    """Read a cycle CSV (format in the module docstring). grade_window_m: elevation smoothing, m."""
    path = Path(path)
    file = str(path)
    if path.is_dir():
        raise DataError("is a directory, expected a cycle CSV file", file=file)
    if not path.is_file():
        raise DataError("cycle file not found", file=file)
    try:
        frame = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
    except pd.errors.EmptyDataError:
        raise DataError("file is empty (expected a header with time_s,speed_mps)", file=file) from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot parse as CSV: {exc}", file=file) from None
    frame.columns = [str(c).strip() for c in frame.columns]
    found = list(frame.columns)
    for col in ("time_s",) if "speed_kmh" in found else ("time_s", "speed_mps"):
        if col not in found:
            raise DataError(f"missing required column (found {found})", file=file, column=col)
    if frame.empty:
        raise DataError("no data rows after the header", file=file, column="time_s")
    time_s = _numeric(frame, "time_s", file)
    speed_col = "speed_mps" if "speed_mps" in found else "speed_kmh"
    speed_raw = _numeric(frame, speed_col, file)
    speed_mps = speed_raw if speed_col == "speed_mps" else units.kmh_to_mps(speed_raw)
    elevation_m = _numeric(frame, "elevation_m", file) if "elevation_m" in found else None
    zeros = np.zeros_like(time_s)
    _validate(time_s, speed_mps, zeros, elevation_m, file=file, speed_col=speed_col, speed_shown=speed_raw)
    if speed_mps.max() > MAX_SPEED_MPS:
        shown = speed_raw.max()
        hint = "probably km/h: name the column speed_kmh" if speed_col == "speed_mps" else "implausible"
        raise DataError(f"max speed above {MAX_SPEED_MPS:g} m/s, {hint}", file=file, column=speed_col,
                        value=float(shown))
    if "grade_frac" in found:
        grade_frac = _numeric(frame, "grade_frac", file)
        i = int(np.argmax(np.abs(grade_frac)))
        if abs(grade_frac[i]) > MAX_GRADE_FRAC:
            raise DataError(f"|grade_frac| > {MAX_GRADE_FRAC:g} at {_where(i, file)}: grade_frac is "
                            "rise/run, not percent", file=file, column="grade_frac",
                            value=float(grade_frac[i]))
        grade_rad = np.arctan(grade_frac)
    elif elevation_m is not None:
        grade_rad = grade_from_elevation(time_s, speed_mps, elevation_m, window_m=grade_window_m).grade_rad
    else:
        grade_rad = zeros
    return Cycle(name=name or path.stem, time_s=time_s, speed_mps=speed_mps, grade_rad=grade_rad,
                 source=source or f"user file {file}", elevation_m=elevation_m)


def available() -> list[str]:
    """Canonical names of the shipped cycles."""
    return sorted(_SHIPPED)


def _canonical(name: str) -> str:
    key = name.strip().lower().replace("-", "_").replace(" ", "_")
    return _ALIASES.get(key, key)


def load(name_or_path) -> Cycle:
    """A shipped cycle by name (case-insensitive, aliases e.g. 'hwy'), or a CSV file by path."""
    text = str(name_or_path)
    if _canonical(text) not in _SHIPPED and Path(text).is_dir():
        raise DataError("is a directory, expected a cycle CSV file or a shipped cycle name", file=text)
    if isinstance(name_or_path, Path) or text.lower().endswith(".csv") or "/" in text or "\\" in text:
        return from_csv(name_or_path)
    key = _canonical(text)
    if key not in _SHIPPED:
        raise ConfigError(f"unknown cycle {text!r}; shipped: {', '.join(available())} "
                          f"(aliases: {', '.join(sorted(_ALIASES))}), or give a path to a .csv file")
    file, window_m = _SHIPPED[key]
    return from_csv(CYCLES_DIR / file, name=key, grade_window_m=window_m,
                    source=f"ev_gym shipped cycles/{file} (see cycles/PROVENANCE.md)")
