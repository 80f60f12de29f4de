"""Acceptance bounds on the held-out fidelity table (`ev-gym validate`), each checked and reported with the trips
that miss it.

The bounds: cabin temperature RMSE <= 3 K on every trip and mean SOC MAE <= 0.3 pp (FASTSim 3 keeps a calibration
only within these), model / measured heater energy within 0.8-1.25 where the car heated (> 0.1 kWh measured) and
<= 0.1 kWh where it did not, every trip's |energy error| <= 8 % and the median <= 4 %. Where the shipped model
misses one, docs/calibration.md section 11 gives the measured floor and what would move it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ev_gym.measured.fidelity import TripFidelity

HEATED_KWH = 0.1                 # a trip on which the car heated: more than this from the measured heater channel
CABIN_RMSE_MAX_K = 3.0           # cabin temperature RMSE, every trip with a cabin sensor
HEATER_RATIO_RANGE = (0.8, 1.25)  # model / measured heater energy, trips where the car heated
ENERGY_ERROR_MAX_FRAC = 0.08     # |trip energy error|, every trip
ENERGY_MEDIAN_MAX_FRAC = 0.04    # median |trip energy error|
SOC_MAE_MEAN_MAX_PP = 0.3        # mean SOC MAE over the trips
FLOORS_DOC = "docs/calibration.md section 11 (the summer cabin): the measured floors and what would move them"


@dataclass(frozen=True, slots=True)
class BoundCheck:
    """One bound: what it asks, what the rows give, whether it holds and the trips that miss it (with values)."""

    bound: str
    measured: str
    met: bool
    misses: tuple[str, ...]


def _misses(rows, value, bad, fmt) -> tuple[str, ...]:
    return tuple(f"{r.trip} {fmt(value(r))}" for r in rows if bad(value(r)))


def check_bounds(rows: list[TripFidelity]) -> list[BoundCheck]:
    """Every bound on a fidelity table (trips without a cabin or heater channel are outside those bounds)."""
    cabin = [r for r in rows if r.cabin_temp_rmse_k is not None]
    heated = [r for r in rows if r.measured_heater_energy_kwh is not None and r.measured_heater_energy_kwh > HEATED_KWH]
    unheated = [r for r in rows if r.measured_heater_energy_kwh is not None
                and r.measured_heater_energy_kwh <= HEATED_KWH]
    soc = float(np.mean([r.soc_mae_pp for r in rows]))
    lo, hi = HEATER_RATIO_RANGE
    checks = [
        (f"cabin temperature RMSE <= {CABIN_RMSE_MAX_K:g} K on every trip", cabin, lambda r: r.cabin_temp_rmse_k,
         lambda v: v > CABIN_RMSE_MAX_K, lambda v: f"{v:.2f} K"),
        (f"heater energy model / measured {lo:g}-{hi:g} where the car heated (> {HEATED_KWH} kWh)", heated,
         lambda r: r.heater_energy_ratio, lambda v: v is None or not lo <= v <= hi,
         lambda v: "-" if v is None else f"{v:.2f}"),
        (f"model heater energy <= {HEATED_KWH} kWh where the car did not heat", unheated,
         lambda r: r.model_heater_energy_kwh, lambda v: v > HEATED_KWH, lambda v: f"{v:.2f} kWh"),
        (f"|energy error| <= {100 * ENERGY_ERROR_MAX_FRAC:g} % on every trip", rows, lambda r: abs(r.energy_error_frac),
         lambda v: v > ENERGY_ERROR_MAX_FRAC, lambda v: f"{100 * v:.1f} %"),
    ]
    out = []
    for bound, subset, value, bad, fmt in checks:
        misses = _misses(subset, value, bad, fmt)
        out.append(BoundCheck(bound, f"{len(subset) - len(misses)} of {len(subset)} trips", not misses, misses))
    median = float(np.median(np.abs([r.energy_error_frac for r in rows])))
    out.append(BoundCheck(f"median |energy error| <= {100 * ENERGY_MEDIAN_MAX_FRAC:g} %", f"{100 * median:.1f} %",
                          median <= ENERGY_MEDIAN_MAX_FRAC, ()))
    worst = max(rows, key=lambda r: r.soc_mae_pp)
    met = soc <= SOC_MAE_MEAN_MAX_PP
    out.append(BoundCheck(f"mean SOC MAE <= {SOC_MAE_MEAN_MAX_PP:g} pp", f"{soc:.2f} pp", met,
                          () if met else (f"worst {worst.trip} {worst.soc_mae_pp:.2f} pp",)))
    return out


def format_bounds(checks: list[BoundCheck]) -> str:
    """Markdown table of the checks, then where the floors of the missed ones are documented."""
    lines = ["| bound | measured | holds | trips that miss it |", "|---|---|---|---|"]
    for c in checks:
        lines.append(f"| {c.bound} | {c.measured} | {'yes' if c.met else 'no'} | {', '.join(c.misses) or '-'} |")
    missed = sum(not c.met for c in checks)
    lines.append("")
    lines.append(f"{len(checks) - missed} of {len(checks)} bounds hold" + (f"; {FLOORS_DOC}" if missed else ""))
    return "\n".join(lines)
