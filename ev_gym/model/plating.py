"""Lithium-plating risk: charge current above a temperature-dependent allowed charge current.

The allowed current is a derating table (C-rate vs battery temperature) shipped in
`ev_gym/data/plating/charge_derating.csv`; its provenance (Battery University BU-410 guidance and
Gao et al., Batteries 8 (2022) 234; the values are estimates) is in `PROVENANCE.md` beside it.
The risk metric of a step is `max(0, -current_a - allowed_c_rate(T) * capacity_ah)` in A (battery
current positive on discharge, so charge is negative); accumulated over an episode it is in A s.
This is a risk indicator for the regen-blending trade-off, not an ageing model.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from ev_gym.errors import DataError

DERATING_CSV = Path(__file__).resolve().parents[1] / "data" / "plating" / "charge_derating.csv"
TEMP_COL, C_RATE_COL = "Temperature [degC]", "Allowed charge [C]"


@dataclass(frozen=True, slots=True, kw_only=True)
class ChargeDerating:
    """Allowed charge C-rate (1/h) at ascending battery temperatures (degC); edge values held outside."""

    temp_c: np.ndarray
    c_rate_per_h: np.ndarray
    source: str

    def __post_init__(self) -> None:
        t, c = self.temp_c, self.c_rate_per_h
        if t.ndim != 1 or t.shape != c.shape or t.size < 2:
            raise DataError("need >= 2 rows of equal length", file=self.source, column=TEMP_COL)
        if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
            raise DataError("temperatures must be finite and strictly ascending", file=self.source, column=TEMP_COL)
        if not (np.all(np.isfinite(c)) and np.all(c >= 0)):
            raise DataError("C-rates must be finite and >= 0", file=self.source, column=C_RATE_COL)

    def allowed_current_a(self, temp_c: float, capacity_ah: float) -> float:
        """Allowed charge current (A, positive) at `temp_c` for a pack of `capacity_ah`."""
        return allowed_charge_current_a(self.temp_c, self.c_rate_per_h, float(temp_c), float(capacity_ah))


def load_derating(path: str | Path = DERATING_CSV) -> ChargeDerating:
    """Read a derating CSV with columns `Temperature [degC],Allowed charge [C]`."""
    import pandas as pd

    frame = pd.read_csv(path)
    for col in (TEMP_COL, C_RATE_COL):
        if col not in frame.columns:
            raise DataError(f"missing column; found {list(frame.columns)}", file=str(path), column=col)
    return ChargeDerating(temp_c=frame[TEMP_COL].to_numpy(np.float64),
                          c_rate_per_h=frame[C_RATE_COL].to_numpy(np.float64), source=str(path))


@njit(cache=True)
def allowed_charge_current_a(table_temp_c, table_c_rate, temp_c: float, capacity_ah: float) -> float:
    """Linear interpolation of the derating table (edge values held) x capacity (A)."""
    n = table_temp_c.size
    if temp_c <= table_temp_c[0]:
        return table_c_rate[0] * capacity_ah
    if temp_c >= table_temp_c[n - 1]:
        return table_c_rate[n - 1] * capacity_ah
    i = 0
    while table_temp_c[i + 1] < temp_c:
        i += 1
    w = (temp_c - table_temp_c[i]) / (table_temp_c[i + 1] - table_temp_c[i])
    return ((1.0 - w) * table_c_rate[i] + w * table_c_rate[i + 1]) * capacity_ah


@njit(cache=True)
def excess_charge_current_a(current_a: float, allowed_a: float) -> float:
    """Charge current beyond the allowed value (A, >= 0); current positive on discharge."""
    return max(0.0, -current_a - allowed_a)
