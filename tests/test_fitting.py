"""Readers and fits: bad input gives clear errors; fits recover known parameters."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ev_gym.errors import DataError
from ev_gym.fitting.rc_fit import fit_rc, hat_basis
from ev_gym.fitting.readers import read_arbin_ocv, read_dynamic
from ev_gym.fitting.table_io import read_table_set
from ev_gym.model.tables import load_cell_tables

SUBSET = Path(__file__).resolve().parents[1] / "ev_gym" / "data" / "a123_subset"
DYN = SUBSET / "dyn" / "A123_DYN_50_P25_s1.csv.gz"
OCV = SUBSET / "ocv" / "A123_OCV_P25_S1.csv.gz"


def _dyn_frame():
    return pd.read_csv(DYN, skipinitialspace=True)


def test_readers_sign_and_units():
    d = read_dynamic(DYN)
    o = read_arbin_ocv(OCV)
    assert d["current_a"].max() > 5.0  # + on discharge
    slow = o[o["step"] == 2]
    assert (slow["current_a"] > 0).all()  # S1 discharges; Arbin sign flipped
    assert slow["voltage_v"].iloc[-1] < slow["voltage_v"].iloc[0]


@pytest.mark.parametrize(
    "mutate, column",
    [
        (lambda df: df.drop(columns=["voltage"]), "voltage"),
        (lambda df: df.assign(voltage=df["voltage"] * 1000.0), "voltage"),
        (lambda df: df.assign(time=df["time"].where(df.index != 50, 0.0)), "time"),
        (lambda df: df.drop(index=range(100, 200)), "time"),
    ],
    ids=["missing", "millivolts", "non-monotonic", "gap"],
)
def test_bad_dynamic_file_names_file_and_column(tmp_path, mutate, column):
    bad = tmp_path / "A123_DYN_50_P25_s1.csv"
    mutate(_dyn_frame()).to_csv(bad, index=False)
    with pytest.raises(DataError) as err:
        read_dynamic(bad)
    assert err.value.file == str(bad) and err.value.column == column
    assert str(bad) in str(err.value)


def test_fit_recovers_synthetic_parameters_and_refuses_without_rest():
    rng = np.random.default_rng(0)
    n, dt = 6000, 1.0
    i = np.repeat(rng.uniform(-3, 5, n // 30), 30)
    i[::500] = 0.0
    i[1000:1300] = 0.0
    soc = 0.9 - np.cumsum(i) * dt / 3600 / 2.0
    from ev_gym.fitting.rc_fit import rc_filter

    r0, r1, tau = 0.012, 0.008, 40.0
    v = 3.3 - r0 * i - rc_filter(r1 * i, tau, dt)
    fit = fit_rc(temp_c=25.0, current_a=i, voltage_v=v, ocv_v=np.full(n, 3.3), soc=soc, dt_s=dt, train=np.ones(n, bool))
    used = hat_basis(soc, fit.soc_grid).sum(axis=0) > 50
    assert np.allclose(fit.r0_ohm[used], r0, rtol=0.05)
    assert np.allclose(fit.r1_ohm[used], r1, rtol=0.15)
    assert 25.0 < fit.tau1_s < 65.0
    busy = np.where(i == 0.0, 1.0, i)
    with pytest.raises(DataError, match="no rest"):
        fit_rc(
            temp_c=25.0, current_a=busy, voltage_v=v, ocv_v=np.full(n, 3.3), soc=soc, dt_s=dt, train=np.ones(n, bool)
        )


@pytest.mark.parametrize("name", ["i3_60ah", "a123_lfp"])
def test_shipped_table_sets_load_and_cover_range(name):
    cell = load_cell_tables(name)
    lo, hi = cell.temp_range_c
    assert lo <= -25.0 and hi >= 45.0
    assert cell.soc_range == (0.0, 1.0)
    ts = read_table_set(Path(__file__).resolve().parents[1] / "ev_gym" / "data" / "battery" / name)
    assert "interim" not in ts.meta["method"]
    # resistance grows monotonically toward the cold at mid SoC
    mid = int(np.argmin(np.abs(ts.rc_soc - 0.5)))
    assert np.all(np.diff(ts.r0_ohm[:, mid]) < 0)
