"""Battery cell lookup tables (OCV, R0, R1, C1 over SoC x temperature) on regular grids.

Format (see docs/CONTRACTS.md): `ocv.csv` with `SoC,Temperature [degC],OCV [V]` and `rc.csv` with
`SoC,Temperature [degC],R0 [Ohm],R1 [Ohm],C1 [F]`, long format, every grid pair present, cell level;
`meta.json` with provenance. Out-of-range policy: the kernel clamps to the grid edge and counts the
clamped steps; `simulate` turns counts into an error (policy 'raise') or reports them ('clamp').
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ev_gym.errors import DataError

BATTERY_DATA_DIR = Path(__file__).resolve().parents[1] / "data" / "battery"
SOC_COL, TEMP_COL = "SoC", "Temperature [degC]"
OCV_COLS = ("OCV [V]",)
RC_COLS = ("R0 [Ohm]", "R1 [Ohm]", "C1 [F]")


@dataclass(frozen=True, slots=True, kw_only=True)
class Grid2D:
    """Values on a regular (temperature x SoC) grid: `values[i_temp, i_soc]`."""

    soc_grid: np.ndarray
    temp_grid_c: np.ndarray
    values: dict[str, np.ndarray]

    @property
    def soc_step(self) -> float:
        return float(self.soc_grid[1] - self.soc_grid[0]) if self.soc_grid.size > 1 else 1.0

    @property
    def temp_step_c(self) -> float:
        return float(self.temp_grid_c[1] - self.temp_grid_c[0]) if self.temp_grid_c.size > 1 else 1.0


@dataclass(frozen=True, slots=True, kw_only=True)
class CellTables:
    """One cell's equivalent-circuit parameters; `ocv` and `rc` grids may differ."""

    name: str
    ocv: Grid2D      # values: "OCV [V]"
    rc: Grid2D       # values: "R0 [Ohm]", "R1 [Ohm]", "C1 [F]"
    meta: dict

    @property
    def temp_range_c(self) -> tuple[float, float]:
        """Temperature range covered by every table (degC)."""
        lo = max(self.ocv.temp_grid_c[0], self.rc.temp_grid_c[0])
        hi = min(self.ocv.temp_grid_c[-1], self.rc.temp_grid_c[-1])
        return float(lo), float(hi)

    @property
    def soc_range(self) -> tuple[float, float]:
        lo = max(self.ocv.soc_grid[0], self.rc.soc_grid[0])
        hi = min(self.ocv.soc_grid[-1], self.rc.soc_grid[-1])
        return float(lo), float(hi)

    def lookup(self, soc: float, temp_c: float) -> dict[str, float]:
        """Bilinear values at one point, for inspection (raises outside the grid)."""
        out = {}
        for grid in (self.ocv, self.rc):
            for key, table in grid.values.items():
                out[key] = _bilinear_checked(grid, table, soc, temp_c, self.name)
        return out


def _bilinear_checked(grid: Grid2D, table: np.ndarray, soc: float, temp_c: float, name: str) -> float:
    if not (grid.soc_grid[0] <= soc <= grid.soc_grid[-1]):
        raise DataError("SoC outside table", file=name, column=SOC_COL, value=soc)
    if not (grid.temp_grid_c[0] <= temp_c <= grid.temp_grid_c[-1]):
        raise DataError("temperature outside table", file=name, column=TEMP_COL, value=temp_c)
    at_soc = np.array([np.interp(soc, grid.soc_grid, row) for row in table])
    return float(np.interp(temp_c, grid.temp_grid_c, at_soc))


def _regular_axis(values: np.ndarray, path: Path, column: str) -> np.ndarray:
    axis = np.unique(values)
    if axis.size > 2:
        steps = np.diff(axis)
        if np.max(np.abs(steps - steps[0])) > 1e-6 * max(1.0, abs(steps[0])):
            raise DataError("grid is not regular (equal steps required)", file=str(path), column=column,
                            value=axis.tolist())
    return axis


def read_grid(path: Path, value_columns: tuple[str, ...]) -> Grid2D:
    """Read one long-format table CSV and check it is a complete regular grid of finite values."""
    try:
        frame = pd.read_csv(path)
    except Exception as err:  # noqa: BLE001 - any parser failure is a data error
        raise DataError(f"cannot parse CSV: {err}", file=str(path)) from None
    for column in (SOC_COL, TEMP_COL, *value_columns):
        if column not in frame.columns:
            raise DataError("missing column", file=str(path), column=column,
                            value=list(frame.columns))
        numeric = pd.to_numeric(frame[column], errors="coerce")
        bad = numeric.isna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise DataError(f"non-numeric or NaN cell at row {row}", file=str(path), column=column,
                            value=frame[column].iloc[row])
        frame[column] = numeric
    soc_axis = _regular_axis(frame[SOC_COL].to_numpy(), path, SOC_COL)
    temp_axis = _regular_axis(frame[TEMP_COL].to_numpy(), path, TEMP_COL)
    if soc_axis[0] < 0 or soc_axis[-1] > 1:
        raise DataError("SoC must lie in [0, 1] (fraction, not %)", file=str(path), column=SOC_COL,
                        value=(soc_axis[0], soc_axis[-1]))
    if temp_axis[0] < -80 or temp_axis[-1] > 120:
        raise DataError("temperature outside -80..120 degC: kelvin given?", file=str(path),
                        column=TEMP_COL, value=(temp_axis[0], temp_axis[-1]))
    if len(frame) != soc_axis.size * temp_axis.size or frame.duplicated([SOC_COL, TEMP_COL]).any():
        raise DataError(f"grid incomplete or duplicated: {len(frame)} rows for "
                        f"{soc_axis.size} SoC x {temp_axis.size} temperatures", file=str(path))
    frame = frame.sort_values([TEMP_COL, SOC_COL])
    values = {}
    for column in value_columns:
        table = frame[column].to_numpy(dtype=float).reshape(temp_axis.size, soc_axis.size)
        if not (table > 0).all():
            i = int(np.flatnonzero(~(table.ravel() > 0))[0])
            raise DataError("values must be > 0", file=str(path), column=column, value=table.ravel()[i])
        values[column] = table
    return Grid2D(soc_grid=soc_axis.astype(float), temp_grid_c=temp_axis.astype(float), values=values)


def load_cell_tables(name_or_path: str | Path) -> CellTables:
    """Load a table set by name (ev_gym/data/battery/<name>) or directory path."""
    path = Path(name_or_path)
    if not path.is_dir():
        path = BATTERY_DATA_DIR / str(name_or_path)
    if not path.is_dir():
        names = sorted(p.name for p in BATTERY_DATA_DIR.iterdir() if p.is_dir())
        raise DataError(f"unknown battery table set; shipped sets: {names}", file=str(name_or_path))
    meta_path = path / "meta.json"
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    return CellTables(name=str(meta.get("name", path.name)), ocv=read_grid(path / "ocv.csv", OCV_COLS),
                      rc=read_grid(path / "rc.csv", RC_COLS), meta=meta)
