"""Plausibility of a loaded trip and of the trip sets of a calibration run: silent nonsense becomes a flag.

Each finding names the file, the channel and the evidence. Errors (`DataError`) where the channel cannot
mean what its name says and a replay would be nonsense; warnings (kept in `Trip.warnings`, printed by
the commands and listed in the loop report) where the trip still replays but a metric or a fit may mislead:

- errors: a channel outside the physical range of the car (`channel_ranges`: heater and A/C power, current,
  voltage, temperatures, SOC steps); battery current sign inconsistent with the SOC change (SOC falls while
  the current integrates to a charge, or the reverse); a SOC fraction in a percent column (every value within
  0..1 yet changing, checked in `ev_gym.measured.columns`); speed above `MAX_SPEED_MPS` (km/h in an m/s
  column: the TUM i3 tops out at 41 m/s); battery current zero in every row (no energy to replay); the same
  trip twice in a run by name or content (`check_distinct`); a trip in both the fit set and the holdout
  (`check_holdout_disjoint`).
- errors (speed unit): with an accelerometer channel that tracks dv/dt, its slope against dv/dt outside
  `ACCEL_SLOPE_RANGE` (km/h labelled m/s reads ~0.28, m/s labelled km/h ~3.6).
- warnings: accelerations beyond tyre grip (99.9th percentile of |dv/dt| above `MAX_ACCEL_MPS2`); SOC
  constant while the current moves charge (stuck channel: the SOC metric is meaningless);
  standstill only (speed below `STANDSTILL_MPS` throughout: the drive model is not exercised); current x
  voltage energy outside `ENERGY_RATIO_RANGE` times the SOC energy (SOC change x nominal capacity x mean
  voltage: a scale or unit wrong, or another capacity).
"""

from __future__ import annotations

import hashlib

import numpy as np

from ev_gym.errors import ConfigError, DataError
from ev_gym.measured.channel_ranges import check_ranges

MAX_SPEED_MPS = 70.0             # 252 km/h: above any car's drive in the data sets; km/h in m/s otherwise
MIN_SOC_CHANGE = 0.01            # SOC change (fraction) needed to judge the current sign
MIN_CHARGE_FOR_STUCK_AH = 1.0    # a constant SOC while this much charge moves (Ah) is a stuck channel
STANDSTILL_MPS = 0.5             # below this the car stands
ENERGY_RATIO_RANGE = (0.67, 1.5)  # current x voltage energy / SOC energy outside this -> warning
MIN_SOC_CHANGE_FOR_ENERGY = 0.02
ACCEL_SLOPE_RANGE = (0.5, 2.0)   # accelerometer vs dv/dt slope (1.0-1.1 on the TUM trips); km/h <-> m/s: 3.6x off
MIN_ACCEL_CORR = 0.8             # the slope is judged only when the accelerometer tracks dv/dt this well
MAX_ACCEL_MPS2 = 8.0             # 99.9th percentile of |dv/dt| above this (0.8 g) -> warning (TUM: <= 3.4)


def discharged_ah(time_s: np.ndarray, current_a: np.ndarray) -> float:
    """Net charge out of the battery (Ah, + discharge), trapezoid rule."""
    return float(np.sum(0.5 * (current_a[1:] + current_a[:-1]) * np.diff(time_s)) / 3600.0)


def trip_findings(arr: dict, *, file: str, nominal_capacity_ah: float) -> list[str]:
    """Checks of a resampled trip's channels (canonical names -> arrays). Raises DataError for the error
    rows of the module table; returns the warnings."""
    t, v, i = arr["time_s"], arr["speed_mps"], arr["battery_current_a"]
    soc, volt = arr["soc"], arr["battery_voltage_v"]
    if v.max() > MAX_SPEED_MPS:
        k = int(np.argmax(v))
        raise DataError(f"speed {v[k]:.1f} m/s at t = {t[k]:g} s is implausible (> {MAX_SPEED_MPS:g} m/s = "
                        f"{3.6 * MAX_SPEED_MPS:.0f} km/h): km/h in an m/s column? name it speed_kmh", file=file,
                        column="speed_mps", value=float(v[k]))
    _speed_unit(arr, file)
    if not np.any(i != 0.0):
        raise DataError("battery current is zero in every row (channel not logged?): no energy to replay",
                        file=file, column="battery_current_a", value=0.0)
    q_ah = discharged_ah(t, i)
    d_soc = float(soc[-1] - soc[0])
    if abs(d_soc) >= MIN_SOC_CHANGE and np.sign(q_ah) == np.sign(d_soc):
        trend = "rises" if d_soc > 0 else "falls"
        raise DataError(f"battery current sign inconsistent with the SOC change: SOC {trend} "
                        f"by {100 * abs(d_soc):.1f} % while the current integrates to {q_ah:+.2f} Ah "
                        "(+ = discharge); is the current positive on charge? (generic schema: "
                        "current_positive = 'charge')", file=file, column="battery_current_a", value=round(q_ah, 3))
    check_ranges(arr, file=file)  # after the sign check: a flipped current names its cause first
    warnings = _accel_warning(arr, file)
    if np.ptp(soc) == 0.0 and abs(q_ah) >= MIN_CHARGE_FOR_STUCK_AH:
        warnings.append(f"{file}: column 'soc': constant SOC {soc[0]:.3f} over the trip while {abs(q_ah):.1f} Ah "
                        f"({100 * abs(q_ah) / nominal_capacity_ah:.1f} % of {nominal_capacity_ah:g} Ah) flowed: "
                        "stuck channel? SOC metrics of this trip are meaningless")
    if v.max() < STANDSTILL_MPS:
        warnings.append(f"{file}: column 'speed_mps': standstill only (max speed {v.max():.2f} m/s < "
                        f"{STANDSTILL_MPS} m/s): the drive model is not exercised by this trip")
    if abs(d_soc) >= MIN_SOC_CHANGE_FOR_ENERGY:
        e_iv_j = float(np.sum(0.5 * (volt[1:] * i[1:] + volt[:-1] * i[:-1]) * np.diff(t)))
        e_soc_j = -d_soc * nominal_capacity_ah * 3600.0 * float(np.mean(volt))
        ratio = e_iv_j / e_soc_j
        lo, hi = ENERGY_RATIO_RANGE
        if not lo <= ratio <= hi:
            warnings.append(f"{file}: columns 'battery_current_a' x 'battery_voltage_v': energy "
                            f"{e_iv_j / 3.6e6:.2f} kWh is {ratio:.2f} x the SOC energy {e_soc_j / 3.6e6:.2f} kWh "
                            f"(SOC change {100 * d_soc:+.1f} % x {nominal_capacity_ah:g} Ah x mean voltage): scale "
                            "or unit of current, voltage or SOC wrong, or another capacity")
    return warnings


def _speed_unit(arr: dict, file: str) -> None:
    """With a longitudinal accelerometer that tracks dv/dt: its slope against dv/dt must be near 1 (a speed
    channel in km/h labelled m/s gives ~0.28, m/s labelled km/h ~3.6): DataError otherwise."""
    acc, t, v = arr.get("accel_mps2"), arr["time_s"], arr["speed_mps"]
    if acc is None or t.size < 10 or not np.all(np.isfinite(acc)):
        return
    dv = np.gradient(v, t)
    if dv.std() == 0 or acc.std() == 0 or np.corrcoef(dv, acc)[0, 1] < MIN_ACCEL_CORR:
        return
    slope = float(np.polyfit(dv, acc, 1)[0])
    lo, hi = ACCEL_SLOPE_RANGE
    if not lo <= slope <= hi:
        hint = "km/h in an m/s column? name it speed_kmh" if slope < lo else "m/s in a km/h column?"
        raise DataError(f"speed implausible for its unit: the accelerometer reads {slope:.2f} x d(speed)/dt "
                        f"(expected ~1): {hint}", file=file, column="speed_mps", value=round(slope, 3))


def _accel_warning(arr: dict, file: str) -> list[str]:
    t, v = arr["time_s"], arr["speed_mps"]
    if t.size < 10:
        return []
    a99 = float(np.percentile(np.abs(np.gradient(v, t)), 99.9))
    if a99 <= MAX_ACCEL_MPS2:
        return []
    return [f"{file}: column 'speed_mps': 99.9th percentile of |d(speed)/dt| is {a99:.1f} m/s^2 (> "
            f"{MAX_ACCEL_MPS2:g} m/s^2, beyond tyre grip): speed in km/h labelled m/s?"]


def content_hash(trip) -> str:
    """SHA-256 of a trip's measured channels (time, speed, current, voltage, SOC): equal for the same data
    under another name."""
    h = hashlib.sha256()
    for col in ("time_s", "speed_mps", "battery_current_a", "battery_voltage_v", "soc"):
        h.update(np.ascontiguousarray(getattr(trip, col), dtype=np.float64).tobytes())
    return h.hexdigest()


def check_distinct(trips, given=None, *, what: str = "trips") -> None:
    """ConfigError when the same trip appears twice (same name, or same content under another name):
    it would weigh twice in every fit."""
    given = list(given) if given is not None else [t.name for t in trips]
    seen_name: dict[str, str] = {}
    seen_hash: dict[str, str] = {}
    for trip, arg in zip(trips, given, strict=True):
        if trip.name in seen_name:
            raise ConfigError(f"{what}: trip {trip.name!r} given twice ({seen_name[trip.name]!r} and {arg!r}); "
                              "each trip may appear once")
        digest = content_hash(trip)
        if digest in seen_hash:
            raise ConfigError(f"{what}: {arg!r} has the same data as {seen_hash[digest]!r} (SHA-256 of time, "
                              "speed, current, voltage, SOC); each trip may appear once")
        seen_name[trip.name], seen_hash[digest] = arg, arg


def check_holdout_disjoint(fit_trips, holdout_trips) -> None:
    """ConfigError when a held-out trip is also in the fit set (by name or content): the holdout would leak."""
    fit_names = {t.name for t in fit_trips}
    fit_hashes = {content_hash(t): t.name for t in fit_trips}
    for t in holdout_trips:
        if t.name in fit_names:
            raise ConfigError(f"--holdout: trip {t.name!r} is also in the fit set; a held-out trip must not be fitted")
        other = fit_hashes.get(content_hash(t))
        if other is not None:
            raise ConfigError(f"--holdout: trip {t.name!r} has the same data as fit trip {other!r}; a held-out "
                              "trip must not be fitted")
