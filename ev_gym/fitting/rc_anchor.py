"""Anchor the cell resistance and RC time constant to the TUM i3's measured pack voltage under load.

The base set's R1 (0.5 R0 at 25 degC) and tau1 (20 s) are assumptions. Driven by the MEASURED current, SOC and
battery temperature of the fit trips, the pack voltage of the kernel's cell model,
V = 96 [OCV(SOC, T) - R0 I - v_rc],  v_rc' = (R1 I - v_rc) / tau1,
is fitted for three temperature-dependent factors on the base tables: f0(T) on R0, f1(T) on R1 and ft(T) on
tau1 = R1 C1 (so C1 takes ft / f1), each piecewise linear on `KNOTS_TEMP_C` and held outside. The SOC shape
and the temperature shape between knots stay the base set's. Least squares on every 1 s sample (the voltage
residual's noise is small against its structure); the factors' standard errors are not used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ev_gym.fitting.pack_tables import N_SERIES, bilinear, pack_ocv_v
from ev_gym.fitting.rc_fit import rc_filter
from ev_gym.model.tables import CellTables

KNOTS_TEMP_C = np.array([0.0, 10.0, 20.0, 30.0])
BOUNDS = {"f0": (0.3, 5.0), "f1": (0.1, 30.0), "ft": (0.1, 100.0)}


@dataclass(frozen=True, slots=True, kw_only=True)
class RcAnchor:
    """Factors on the base tables at `knots_temp_c`, and the pack-voltage RMSE (V) before and after."""

    knots_temp_c: np.ndarray
    f0: np.ndarray
    f1: np.ndarray
    ft: np.ndarray
    rmse_before_v: float
    rmse_after_v: float
    n_samples: int

    def factors(self, temp_c) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(temp_c, float)
        return tuple(np.interp(t, self.knots_temp_c, f) for f in (self.f0, self.f1, self.ft))


def _trip_arrays(trip, tables: CellTables) -> dict:
    soc, temp = trip.soc, trip.battery_temp_c
    return {"i": np.asarray(trip.battery_current_a, float), "v": np.asarray(trip.battery_voltage_v, float),
            "temp": temp, "dt": trip.dt_s, "ocv": pack_ocv_v(tables, soc, temp, N_SERIES),
            "r0": N_SERIES * bilinear(tables.rc, "R0 [Ohm]", soc, temp),
            "r1": N_SERIES * bilinear(tables.rc, "R1 [Ohm]", soc, temp),
            "tau": bilinear(tables.rc, "R1 [Ohm]", soc, temp) * bilinear(tables.rc, "C1 [F]", soc, temp)}


def pack_voltage_v(a: dict, f0, f1, ft) -> np.ndarray:
    """Model pack voltage (V) of one trip's arrays with the factors applied per sample. The RC branch uses
    the trip's median time constant (a per-sample tau changes by < 1 % over a trip's temperature range)."""
    tau = float(np.median(a["tau"] * ft))
    v_rc = rc_filter(a["i"] * a["r1"] * f1, tau, a["dt"])
    return a["ocv"] - a["i"] * a["r0"] * f0 - v_rc


def fit_rc_anchor(trips, tables: CellTables, *, knots=KNOTS_TEMP_C) -> RcAnchor:
    """Fit the factors on `trips` (each with a battery temperature channel)."""
    arrays = [_trip_arrays(t, tables) for t in trips if t.battery_temp_c is not None]
    if not arrays:
        raise ValueError("rc anchor: no trip with a battery temperature channel")
    k = knots.size

    def resid(x):
        f0, f1, ft = x[:k], x[k:2 * k], x[2 * k:]
        out = []
        for a in arrays:
            g0, g1, gt = (np.interp(a["temp"], knots, f) for f in (f0, f1, ft))
            out.append(a["v"] - pack_voltage_v(a, g0, g1, gt))
        return np.concatenate(out)

    x0 = np.ones(3 * k)
    lo = np.concatenate([np.full(k, BOUNDS[n][0]) for n in ("f0", "f1", "ft")])
    hi = np.concatenate([np.full(k, BOUNDS[n][1]) for n in ("f0", "f1", "ft")])
    sol = least_squares(resid, x0, bounds=(lo, hi), x_scale=np.where(np.arange(3 * k) >= 2 * k, 3.0, 1.0))
    r0 = resid(x0)
    return RcAnchor(knots_temp_c=np.asarray(knots, float), f0=sol.x[:k], f1=sol.x[k:2 * k], ft=sol.x[2 * k:],
                    rmse_before_v=float(np.sqrt(np.mean(r0**2))), rmse_after_v=float(np.sqrt(np.mean(sol.fun**2))),
                    n_samples=int(sol.fun.size))


def anchored_rc(tables: CellTables, anchor: RcAnchor) -> dict[str, np.ndarray]:
    """R0, R1, C1 grids [nT, nSOC] (cell, Ohm / F) of the base set with the factors at each grid temperature."""
    g0, g1, gt = anchor.factors(tables.rc.temp_grid_c)
    v = tables.rc.values
    return {"R0 [Ohm]": v["R0 [Ohm]"] * g0[:, None], "R1 [Ohm]": v["R1 [Ohm]"] * g1[:, None],
            "C1 [F]": v["C1 [F]"] * (gt / g1)[:, None]}
