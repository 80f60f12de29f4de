"""`Trip`: one measured trip at the model step, with its metadata and the repairs made to it."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ev_gym.grade import grade_from_accelerometer, grade_from_elevation
from ev_gym.measured.columns import EXTRA, OPTIONAL, REQUIRED
from ev_gym.measured.plausibility import trip_findings
from ev_gym.measured.repairs import Limits, Repair
from ev_gym.measured.resample import resample_mean
from ev_gym.measured.trip_repair import repair_trip

# TUM elevation: coarse fixes interpolated in time -> smooth over 200 m of travelled distance.
GRADE_WINDOW_M = 200.0
# An accelerometer channel is used for the grade only if it tracks dv/dt (corr >= this); else elevation.
MIN_ACCEL_CORR = 0.8
WITHHOLDABLE = {"heater": "heater_power_w", "aircon": "aircon_power_w",
                "battery_temp": "battery_temp_c", "elevation": "elevation_m"}


def measured_key(column: str) -> str:
    """`extras` key under which a withheld channel keeps its measured values: heater_power_w ->
    heater_power_measured_w, battery_temp_c -> battery_temp_measured_c."""
    return column.replace("_w", "_measured_w").replace("_c", "_measured_c")


@dataclass(frozen=True, slots=True, kw_only=True)
class TripMeta:
    """Per-trip metadata (TUM overview.csv or the generic schema header)."""

    ambient_temp_c: float | None = None      # at start, degC
    cabin_setpoint_c: float | None = None    # target cabin temperature, degC
    extra_mass_kg: float = 0.0               # from notes such as '+70 kg'
    note: str = ""
    season: str = ""                         # 'summer' | 'winter' | ''
    date: str = ""
    route: str = ""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True, slots=True, kw_only=True)
class Trip:
    """Measured channels on a uniform time grid (SI, current + on discharge). Optional channels are None
    when absent or withheld. `grade_rad` is from `ev_gym.grade.grade_from_accelerometer` when a
    longitudinal accelerometer channel (`accel_mps2`) is present and plausible, else from
    `grade_from_elevation` (zeros without either); `grade_source` says which ('accelerometer',
    'elevation', 'none') and `grade_info` what was done (bias, clamped samples, fallback reason)."""

    name: str
    source: str                               # provenance: file and dataset
    time_s: np.ndarray
    speed_mps: np.ndarray
    battery_current_a: np.ndarray
    battery_voltage_v: np.ndarray
    soc: np.ndarray                           # 0..1
    ambient_temp_c: np.ndarray
    grade_rad: np.ndarray
    elevation_m: np.ndarray | None = None
    battery_temp_c: np.ndarray | None = None
    heater_power_w: np.ndarray | None = None
    aircon_power_w: np.ndarray | None = None
    extras: dict = field(default_factory=dict)  # further channels (canonical SI names)
    meta: TripMeta = field(default_factory=TripMeta)
    repairs: tuple[Repair, ...] = ()
    withheld: tuple[str, ...] = ()
    grade_source: str = "none"                # 'accelerometer' | 'elevation' | 'none'
    grade_info: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()            # plausibility findings that do not stop a replay (plausibility.py)

    @property
    def dt_s(self) -> float:
        return float(self.time_s[1] - self.time_s[0])

    @property
    def n_steps(self) -> int:
        return int(self.time_s.size)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0] + self.dt_s)

    @property
    def battery_power_w(self) -> np.ndarray:
        """Terminal power, W, positive out of the battery."""
        return self.battery_voltage_v * self.battery_current_a

    @property
    def energy_j(self) -> float:
        """Net battery energy out over the trip, J."""
        return float(np.sum(self.battery_power_w) * self.dt_s)

    @property
    def distance_m(self) -> float:
        return float(np.sum(self.speed_mps) * self.dt_s)

    def to_cycle(self):
        """The measured speed and grade as an `ev_gym.cycles.Cycle` for replay."""
        from ev_gym.cycles import Cycle

        return Cycle(name=self.name, time_s=self.time_s.copy(), speed_mps=self.speed_mps.copy(),
                     grade_rad=self.grade_rad.copy(), source=self.source,
                     elevation_m=None if self.elevation_m is None else self.elevation_m.copy())

    def withheld_value(self, channel: str):
        """The measured values of a withheld channel ('heater', ...), kept in `extras`; None if absent."""
        return self.extras.get(measured_key(WITHHOLDABLE[channel]))

    def restore(self, channels) -> Trip:
        """Inverse of `withhold`: declare the named withheld channels again with their measured values."""
        back = {WITHHOLDABLE[ch]: self.withheld_value(ch) for ch in channels if self.withheld_value(ch) is not None}
        return dataclasses.replace(self, withheld=tuple(w for w in self.withheld if w not in channels), **back)

    def withhold(self, channels) -> Trip:
        """Copy without the named channels ('heater', 'aircon', 'battery_temp', 'elevation')."""
        changes, extras = {}, dict(self.extras)
        for ch in channels:
            if ch not in WITHHOLDABLE:
                from ev_gym.errors import ConfigError

                raise ConfigError(f"--withhold / withhold: unknown channel {ch!r}; choose from {sorted(WITHHOLDABLE)}")
            col = WITHHOLDABLE[ch]
            changes[col] = None
            if getattr(self, col) is not None:   # kept for checking an attribution, never fed to the model
                extras[measured_key(col)] = getattr(self, col)
        return dataclasses.replace(self, withheld=tuple(sorted({*self.withheld, *channels})), extras=extras,
                                   **changes)

    def to_frame(self) -> pd.DataFrame:
        """Channels as a DataFrame in the generic schema (canonical SI names)."""
        cols = {c: getattr(self, c) for c in (*REQUIRED, *OPTIONAL) if getattr(self, c) is not None}
        cols.update({c: v for c, v in self.extras.items() if "_measured_" not in c})
        return pd.DataFrame(cols)


def trip_from_frame(df: pd.DataFrame, *, name: str, source: str, meta: TripMeta, dt_s: float = 1.0,
                    limits: Limits | None = None, grade_window_m: float = GRADE_WINDOW_M,
                    repairs: tuple[Repair, ...] = (), file: str | None = None) -> Trip:
    """Canonical native-rate frame -> validated, repaired, resampled `Trip`. `file`: the path named in
    errors and warnings (default: `source`)."""
    file = source if file is None else file
    clean, found = repair_trip(df, file=file, limits=limits)
    res, n_empty = resample_mean(clean, dt_s)
    all_repairs = [*repairs, *found]
    if n_empty:
        all_repairs.append(Repair(column="time_s", rows=(), action=f"{n_empty} empty {dt_s} s bins "
                                  "interpolated while resampling"))
    if res["time_s"].size < 2:
        from ev_gym.errors import DataError

        raise DataError(f"trip shorter than two steps of {dt_s} s", file=file)
    arr = {c: res[c].to_numpy() for c in res.columns}
    warnings = trip_findings(arr, file=file, nominal_capacity_ah=(limits or Limits()).nominal_capacity_ah)
    grade, grade_source, grade_info = trip_grade(arr, grade_window_m)
    extras = {c: arr[c] for c in EXTRA if c in arr}
    return Trip(name=name, source=source, grade_rad=grade, grade_source=grade_source, grade_info=grade_info,
                meta=meta, repairs=tuple(all_repairs), warnings=tuple(warnings),
                extras=extras, **{c: arr.get(c) for c in (*REQUIRED, *OPTIONAL)})


def trip_grade(arr: dict, grade_window_m: float = GRADE_WINDOW_M) -> tuple[np.ndarray, str, dict]:
    """Grade (rad) of a resampled trip, its source and what was done.

    With an accelerometer channel (`accel_mps2`) that tracks dv/dt (corr >= MIN_ACCEL_CORR):
    `grade_from_accelerometer`, its bias removed so the integrated rise equals the net elevation change
    of the elevation channel (no bias removal without one). Otherwise `grade_from_elevation`."""
    info: dict = {}
    elev = arr.get("elevation_m")
    acc = arr.get("accel_mps2")
    if acc is not None and np.all(np.isfinite(acc)) and arr["time_s"].size >= 3:
        dh = float(elev[-1] - elev[0]) if elev is not None else None
        res = grade_from_accelerometer(arr["time_s"], arr["speed_mps"], acc, elevation_change_m=dh)
        info = {"bias_mps2": res.bias_mps2, "elevation_change_m": dh, "accel_corr": res.accel_corr,
                "n_clamped": res.n_clamped, "smooth_s": res.smooth_s}
        if res.accel_corr >= MIN_ACCEL_CORR:
            return res.grade_rad, "accelerometer", info
        info = {"fallback": f"accelerometer rejected: corr(accel, dv/dt) = {res.accel_corr:.2f} "
                            f"< {MIN_ACCEL_CORR}"}
    if elev is not None:
        res = grade_from_elevation(arr["time_s"], arr["speed_mps"], elev, window_m=grade_window_m)
        return res.grade_rad, "elevation", {**info, "window_m": res.window_m, "n_clamped": res.n_clamped}
    return np.zeros_like(arr["time_s"]), "none", info
