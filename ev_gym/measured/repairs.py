"""The record of a repair made to measured data (`Repair`), the thresholds of the repair policy (`Limits`,
see `trip_repair`) and the run finder both the repair and the channel rebuilds use."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True, kw_only=True)
class Repair:
    """One change made to the measured data. Rows are 0-based data rows of the input, [start, stop)."""

    column: str
    rows: tuple[tuple[int, int], ...]
    action: str

    @property
    def n_rows(self) -> int:
        return int(sum(b - a for a, b in self.rows))

    def to_dict(self) -> dict:
        return {"column": self.column, "rows": [list(r) for r in self.rows], "n_rows": self.n_rows,
                "action": self.action}


@dataclass(frozen=True, slots=True, kw_only=True)
class Limits:
    """Thresholds of the validation policy."""

    max_gap_s: float = 5.0             # larger time gaps are an error, s
    max_nan_run_s: float = 5.0         # longer interior NaN runs are not interpolated, s
    max_trim_frac: float = 0.25        # at most this share of rows trimmed at the ends
    max_negative_speed_mps: float = 0.5
    max_negative_power_w: float = 200.0  # heater/A/C readings down to -this are clipped to 0
    temp_range_c: tuple[float, float] = (-50.0, 80.0)
    voltage_range_v: tuple[float, float] = (1.0, 1000.0)
    current_abs_max_a: float = 2000.0
    max_interpolated_s: float = 10.0   # straight-line runs at least this long are synthetic, s
    nominal_capacity_ah: float = 60.0  # SOC rebuild when the trip's own SOC span cannot fit it (BMW i3 60 Ah)
    min_soc_span_for_capacity: float = 0.02  # SOC span needed to fit the capacity for a SOC rebuild
    max_slow_gap_s: float = 900.0      # longest gap interpolated in a temperature channel, s


TEMP_COLUMNS = ("ambient_temp_c", "battery_temp_c", "battery_temp_max_c", "cabin_temp_c")
POWER_COLUMNS = ("heater_power_w", "aircon_power_w")


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges where mask is True."""
    m = np.concatenate(([False], np.asarray(mask, bool), [False]))
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]
