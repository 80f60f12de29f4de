"""Physical range of every measured channel, from the car's parameters: a value outside it is an error.

A channel that reads beyond what the car can do (a heater drawing several times its rating, a pack current
past the cells' limit, a voltage outside the cells' window, a SOC that jumps faster than the largest current
can move it) is a unit, scale or logging fault; replaying it would give a wrong energy balance without a word
(the heater channel of issue 23, several times its values, replayed with a +57 % energy error).
`check_ranges` raises a `DataError` naming the file, the channel, the value, its time and the bound with its
source. The bounds are the car's
ratings (`ModelConfig`, default i3_tum) times `MARGIN`, wide enough for the shipped TUM trips, whose cold
PTC heater peaks at 7.04 kW = 1.28x its 5.5 kW rating (inrush of a cold PTC), the A/C at 2.92 kW (rating
3 kW), the current at 395 A (410 A), the pack at 320..394 V (288..398 V), SOC steps at 0.18 %/s.
Temperatures: the ranges the car can meet (ambient on Earth, the cells' survival window).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ev_gym.errors import DataError

MARGIN = 1.5                     # power and current bounds: rating x MARGIN
VOLTAGE_MARGIN = (0.85, 1.05)    # pack voltage bounds: cell window x n_series x these
SOC_STEP_FLOOR = 0.005           # SOC step allowed whatever the current (a quantised or re-estimated SOC)


@dataclass(frozen=True, slots=True, kw_only=True)
class ChannelRanges:
    """Bounds of the measured channels (SI, canonical names); `source` names the car they come from."""

    heater_power_max_w: float        # cabin PTC heater rating x MARGIN
    aircon_power_max_w: float        # A/C compressor rating x MARGIN
    current_discharge_max_a: float   # pack discharge limit x MARGIN (+ = discharge)
    current_charge_max_a: float      # pack charge limit x MARGIN
    voltage_range_v: tuple[float, float]
    soc_rate_max_per_s: float        # largest pack current / pack capacity x MARGIN, 1/s
    ambient_temp_range_c: tuple[float, float] = (-45.0, 55.0)
    battery_temp_range_c: tuple[float, float] = (-40.0, 70.0)
    cabin_temp_range_c: tuple[float, float] = (-45.0, 90.0)
    source: str = ""

    @classmethod
    def from_config(cls, cfg) -> ChannelRanges:
        """The ranges of the car described by a `ModelConfig`."""
        b, cab = cfg.battery, cfg.cabin
        discharge_a = b.n_parallel * b.cell_current_max_discharge_a
        charge_a = b.n_parallel * b.cell_current_max_charge_a
        return cls(heater_power_max_w=MARGIN * cab.cabin_heater_power_max_w,
                   aircon_power_max_w=MARGIN * cab.aircon_power_max_w,
                   current_discharge_max_a=MARGIN * discharge_a, current_charge_max_a=MARGIN * charge_a,
                   voltage_range_v=(VOLTAGE_MARGIN[0] * b.pack_voltage_min_v, VOLTAGE_MARGIN[1] * b.pack_voltage_max_v),
                   soc_rate_max_per_s=MARGIN * max(discharge_a, charge_a) / b.pack_capacity_as,
                   source=f"config {cfg.name!r} x {MARGIN:g}")


def default_ranges() -> ChannelRanges:
    from ev_gym.config import load_config

    return ChannelRanges.from_config(load_config())


def _bounds(r: ChannelRanges) -> dict[str, tuple[float, float, str]]:
    """channel -> (low, high, what the bound is)."""
    return {
        "heater_power_w": (-np.inf, r.heater_power_max_w, "cabin PTC heater rating (cabin.cabin_heater_power_max_w)"),
        "aircon_power_w": (-np.inf, r.aircon_power_max_w, "A/C rating (cabin.aircon_power_max_w)"),
        "battery_current_a": (-r.current_charge_max_a, r.current_discharge_max_a,
                              "pack current limits (battery.cell_current_max_*_a x n_parallel)"),
        "battery_voltage_v": (*r.voltage_range_v, "pack voltage window (battery.cell_voltage_*_v x n_series)"),
        "ambient_temp_c": (*r.ambient_temp_range_c, "ambient temperatures a car meets"),
        "battery_temp_c": (*r.battery_temp_range_c, "cell survival window"),
        "battery_temp_max_c": (*r.battery_temp_range_c, "cell survival window"),
        "cabin_temp_c": (*r.cabin_temp_range_c, "cabin temperatures a parked car reaches"),
    }


def check_ranges(arr: dict, *, file: str, ranges: ChannelRanges | None = None) -> None:
    """DataError for the first channel of a resampled trip (canonical names -> arrays) outside its range, or
    a SOC step faster than the largest current can move the SOC."""
    r = default_ranges() if ranges is None else ranges
    t = arr["time_s"]
    for column, (lo, hi, what) in _bounds(r).items():
        x = arr.get(column)
        if x is None:
            continue
        bad = np.flatnonzero((x < lo) | (x > hi))
        if bad.size:
            k = int(bad[np.argmax(np.abs(x[bad]))])
            raise DataError(f"physically implausible: {x[k]:g} at t = {t[k]:g} s ({bad.size} rows) is outside "
                            f"{lo:g}..{hi:g}, the {what}, {r.source}; a unit or scale error in the logger?",
                            file=file, column=column, value=float(x[k]))
    soc = arr.get("soc")
    if soc is not None and soc.size > 1:
        step_max = SOC_STEP_FLOOR + r.soc_rate_max_per_s * np.diff(t)
        steps = np.abs(np.diff(soc))
        bad = np.flatnonzero(steps > step_max)
        if bad.size:
            k = int(bad[np.argmax(steps[bad])])
            raise DataError(f"physically implausible SOC step: {100 * steps[k]:.2f} % in {t[k + 1] - t[k]:g} s at "
                            f"t = {t[k + 1]:g} s ({bad.size} steps) exceeds {100 * step_max[k]:.2f} % (the largest "
                            f"pack current for that time, {r.source}, + {100 * SOC_STEP_FLOOR:g} %)",
                            file=file, column="soc", value=float(steps[k]))
