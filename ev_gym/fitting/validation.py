"""Cell-level validation with the project's battery kernel (ev_gym.model.battery.simulate_current_profile).

Each dynamic run is simulated from its start (SoC 1, relaxed) at its test temperature with the
fitted table set; errors are taken on the held-out fold only.
"""

from __future__ import annotations

import tempfile

import numpy as np
import pandas as pd

from ev_gym.fitting.dynamic import VALIDATION_FOLD, DynamicRun
from ev_gym.fitting.table_io import TableSet, write_table_set
from ev_gym.model.battery import simulate_current_profile
from ev_gym.model.tables import load_cell_tables

RMSE_BOUND_V = {25.0: 0.030, -25.0: 0.100}


def validate(tables: TableSet, runs: list[DynamicRun]) -> pd.DataFrame:
    """Per temperature: held-out terminal-voltage RMSE and max |error| (mV), + training RMSE."""
    with tempfile.TemporaryDirectory() as tmp:
        cell = load_cell_tables(write_table_set(tables, tmp))
    rows = []
    for run in runs:
        sim = simulate_current_profile(cell, run.current_a, run.dt_s, 1.0, run.temp_c, run.capacity_ah)
        err = sim["voltage_v"] - run.voltage_v
        held = run.fold == VALIDATION_FOLD
        train = ~held
        rows.append(
            {
                "Temperature [degC]": run.temp_c,
                "held-out RMSE [mV]": 1e3 * float(np.sqrt(np.mean(err[held] ** 2))),
                "held-out max error [mV]": 1e3 * float(np.max(np.abs(err[held]))),
                "training RMSE [mV]": 1e3 * float(np.sqrt(np.mean(err[train] ** 2))),
                "held-out samples": int(held.sum()),
                "bound [mV]": 1e3 * RMSE_BOUND_V.get(run.temp_c, np.nan),
            }
        )
    return pd.DataFrame(rows)
