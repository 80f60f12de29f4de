"""Write and read battery table sets in the CONTRACTS.md format (ocv.csv, rc.csv, meta.json)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

OCV_COLUMNS = ("SoC", "Temperature [degC]", "OCV [V]")
RC_COLUMNS = ("SoC", "Temperature [degC]", "R0 [Ohm]", "R1 [Ohm]", "C1 [F]")
META_KEYS = ("name", "source", "licence", "method", "fit_date", "cell_capacity_ah", "chemistry", "notes")


@dataclass(frozen=True, slots=True, kw_only=True)
class TableSet:
    """Cell-level tables on regular grids; arrays are [n_temp, n_soc]."""

    ocv_soc: np.ndarray  # SoC grid of ocv_v, 0..1 ascending
    ocv_temp_c: np.ndarray  # temperature grid of ocv_v, degC ascending
    ocv_v: np.ndarray  # open-circuit voltage, V
    rc_soc: np.ndarray  # SoC grid of the RC tables
    rc_temp_c: np.ndarray  # temperature grid of the RC tables, degC
    r0_ohm: np.ndarray  # series resistance, Ohm
    r1_ohm: np.ndarray  # RC-branch resistance, Ohm
    c1_f: np.ndarray  # RC-branch capacitance, F
    meta: dict

    def __post_init__(self):
        for name, soc, temp in (
            ("ocv_v", self.ocv_soc, self.ocv_temp_c),
            ("r0_ohm", self.rc_soc, self.rc_temp_c),
            ("r1_ohm", self.rc_soc, self.rc_temp_c),
            ("c1_f", self.rc_soc, self.rc_temp_c),
        ):
            arr = getattr(self, name)
            if arr.shape != (temp.size, soc.size):
                raise ValueError(f"{name} has shape {arr.shape}, expected {(temp.size, soc.size)}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} has non-finite entries")
        for name in ("r0_ohm", "r1_ohm", "c1_f"):
            if np.any(getattr(self, name) <= 0.0):
                raise ValueError(f"{name} must be > 0")
        missing = [k for k in META_KEYS if k not in self.meta]
        if missing:
            raise ValueError(f"meta lacks keys {missing}")


def _long(soc: np.ndarray, temp_c: np.ndarray, **values: np.ndarray) -> pd.DataFrame:
    """Long-format frame, SoC fastest within each temperature."""
    tt, ss = np.meshgrid(temp_c, soc, indexing="ij")
    data = {"SoC": np.round(ss.ravel(), 6), "Temperature [degC]": np.round(tt.ravel(), 6)}
    data.update({k: v.ravel() for k, v in values.items()})
    return pd.DataFrame(data)


def write_table_set(tables: TableSet, directory: str | Path) -> Path:
    """Write ocv.csv, rc.csv and meta.json into ``directory`` (created if needed)."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    ocv = _long(tables.ocv_soc, tables.ocv_temp_c, **{"OCV [V]": tables.ocv_v})
    ocv.to_csv(out / "ocv.csv", index=False, float_format="%.6g")
    rc = _long(
        tables.rc_soc, tables.rc_temp_c, **{"R0 [Ohm]": tables.r0_ohm, "R1 [Ohm]": tables.r1_ohm, "C1 [F]": tables.c1_f}
    )
    rc.to_csv(out / "rc.csv", index=False, float_format="%.6g")
    (out / "meta.json").write_text(json.dumps(tables.meta, indent=2, sort_keys=False) + "\n")
    return out


def read_table_set(directory: str | Path) -> TableSet:
    """Read a table set written by :func:`write_table_set` through the core loader (`ev_gym.model.tables`)."""
    from ev_gym.model.tables import OCV_COLS, RC_COLS, load_cell_tables

    cells = load_cell_tables(Path(directory))
    ocv, rc = cells.ocv, cells.rc
    return TableSet(
        ocv_soc=ocv.soc_grid,
        ocv_temp_c=ocv.temp_grid_c,
        ocv_v=ocv.values[OCV_COLS[0]],
        rc_soc=rc.soc_grid,
        rc_temp_c=rc.temp_grid_c,
        r0_ohm=rc.values[RC_COLS[0]],
        r1_ohm=rc.values[RC_COLS[1]],
        c1_f=rc.values[RC_COLS[2]],
        meta=cells.meta,
    )
