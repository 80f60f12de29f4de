"""Pack-level reads of a cell table set (OCV, R0; bilinear in SOC x temperature, clamped to the grid) shared
by the OCV anchor and the RC anchor fits. n_series: cells in series (the BMW i3 pack: 96)."""

from __future__ import annotations

import numpy as np

from ev_gym.model.tables import CellTables

N_SERIES = 96


def pack_ocv_v(tables: CellTables, soc, temp_c, n_series: int = N_SERIES) -> np.ndarray:
    """Pack OCV (V) of a table set, bilinear in (SOC, temperature), clamped to the grid."""
    return n_series * bilinear(tables.ocv, "OCV [V]", soc, temp_c)


def pack_r0_ohm(tables: CellTables, soc, temp_c, n_series: int = N_SERIES) -> np.ndarray:
    return n_series * bilinear(tables.rc, "R0 [Ohm]", soc, temp_c)


def bilinear(grid, key, soc, temp_c) -> np.ndarray:
    soc, temp_c = np.broadcast_arrays(np.asarray(soc, float), np.asarray(temp_c, float))
    rows = grid.values[key]
    at_soc = np.array([np.interp(soc.ravel(), grid.soc_grid, row) for row in rows])   # [nT, n]
    t = np.clip(temp_c.ravel(), grid.temp_grid_c[0], grid.temp_grid_c[-1])
    i = np.clip(np.searchsorted(grid.temp_grid_c, t) - 1, 0, grid.temp_grid_c.size - 2)
    w = (t - grid.temp_grid_c[i]) / (grid.temp_grid_c[i + 1] - grid.temp_grid_c[i])
    cols = np.arange(t.size)
    return ((1 - w) * at_soc[i, cols] + w * at_soc[i + 1, cols]).reshape(soc.shape)
