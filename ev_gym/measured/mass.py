"""What the loop says about mass: a forced single-trip fit of `extra_mass` (kg) on each trip, on top of a
calibrated model, compared between trips with a declared extra load (overview notes such as '+70 kg') and
trips without one; and joint fits of trip groups that share a load. The honest real-data test of the
extra_mass effect (docs/calibration.md section 3).

Noise floor: a single trip's fit scatters far more from trip to trip than its own standard error says (wind,
tyres, driver and grade errors are constant within a trip, so no resampling inside one trip sees them). The
floor is MEASURED: the standard deviation of the forced fits on the trips with no declared load (the
baseline trips; their mean is the baseline); with fewer than MIN_BASELINE_TRIPS of them, `ev-gym mass-check` on
the shipped default (channels fed) takes the shipped floor (`shipped_floor`: the same fits on the 11 floor trips
of `studies.coverage_study`). A trip's extra load is its fit minus the baseline, with the
interval t * sqrt(se_block^2 + floor^2 (1 + 1/n_baseline)); a group of n trips fitted jointly has
t * sqrt(se_block^2 + floor^2 (1/n + 1/n_baseline)), t of Student with n_baseline - 1 degrees of freedom.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from ev_gym.measured.calibrated_model import CalibratedModel
from ev_gym.measured.pipeline import fit_single

LEVEL = 0.95


def welch(a: np.ndarray, b: np.ndarray, level: float = LEVEL) -> dict:
    """Difference of means a - b with Welch's t interval (unequal variances)."""
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = float(np.sqrt(va + vb))
    df = float((va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1)))
    half = float(stats.t.ppf(0.5 + level / 2, df)) * se
    diff = float(a.mean() - b.mean())
    return {"diff": diff, "se": se, "df": df, "ci": [diff - half, diff + half], "level": level}


# With fewer trips than this without a declared load, mass-check takes the shipped floor when it applies
MIN_BASELINE_TRIPS = 5


def noise_floor(fitted_kg: np.ndarray) -> dict:
    """Baseline (mean, kg) and noise floor (SD, kg) of forced fits on trips with no declared load; None
    values with fewer than two such trips."""
    n = int(fitted_kg.size)
    return {"n": n, "baseline_kg": float(fitted_kg.mean()) if n else None,
            "floor_kg": float(fitted_kg.std(ddof=1)) if n > 1 else None,
            "source": f"the {n} trips of this check without a declared load"}


def shipped_floor(base: CalibratedModel) -> dict | None:
    """The extra_mass floor measured on the shipped floor trips (`uncertainty.load_floors`, channels fed) in
    mass-check's terms: the mean and the raw SD (kg) of their forced fits; None unless `base` is the model it
    was measured on."""
    from ev_gym.measured.uncertainty import load_floors

    rec = load_floors()
    f = rec.get("floors", {}).get("extra_mass")
    if f is None or base.config.name != rec.get("base"):
        return None
    n = int(f["n_trips"])
    return {"n": n, "baseline_kg": float(f["mean"][0]), "floor_kg": float(np.sqrt(f["cov_raw"][0][0])),
            "source": f"the shipped floor: {n} trips of {rec['base']} without a declared load "
                      "(ev_gym/data/calibration/trip_floors.json)"}


def excess_interval(fitted_kg: float, se_block_kg: float, floor: dict, n_trips: int, level: float = LEVEL) -> dict:
    """Extra load over the baseline (kg) of a fit on `n_trips` trips, with its interval (module docstring)."""
    if floor["floor_kg"] is None:
        return {"excess_kg": None, "half_width_kg": None, "interval_kg": None}
    excess = fitted_kg - floor["baseline_kg"]
    se = float(np.sqrt(se_block_kg**2 + floor["floor_kg"] ** 2 * (1.0 / n_trips + 1.0 / floor["n"])))
    half = float(stats.t.ppf(0.5 + level / 2, floor["n"] - 1)) * se
    return {"excess_kg": float(excess), "se_kg": se, "half_width_kg": half,
            "interval_kg": [float(excess - half), float(excess + half)]}


def mass_check(trips, base: CalibratedModel, *, groups=(), fallback: dict | None = None) -> dict:
    """Per trip: fitted extra mass (kg) +- SE (Jacobian and block sandwich) and the declared extra mass, and
    its excess over the baseline with the noise floor's interval; per group (declared > 0 or not): mean and
    SD of the fitted values; the noted-minus-unnoted difference (Welch CI) against the mean declared extra
    mass (needs at least two trips in each group); per trip group in `groups` (tuples of trip names): the
    joint fit of one extra mass on all its trips, its excess and interval, and its trips' mean declared load.
    `fallback` (`shipped_floor`): the floor used when fewer than MIN_BASELINE_TRIPS trips have no declared load
    (the report's noise_floor.source says which floor)."""
    rows = []
    for t in trips:
        f = fit_single([t], base, "extra_mass")
        rows.append({"trip": t.name, "fitted_kg": f["value"], "stderr_kg": f["stderr"],
                     "stderr_block_kg": f["stderr_block"], "declared_kg": float(t.meta.extra_mass_kg),
                     "note": t.meta.note})
    noted = np.array([r["fitted_kg"] for r in rows if r["declared_kg"] > 0])
    plain = np.array([r["fitted_kg"] for r in rows if r["declared_kg"] <= 0])
    declared = np.array([r["declared_kg"] for r in rows if r["declared_kg"] > 0])
    floor = noise_floor(plain)
    if floor["n"] < MIN_BASELINE_TRIPS and fallback is not None:
        floor = dict(fallback)
    for r in rows:
        r.update(excess_interval(r["fitted_kg"], r["stderr_block_kg"], floor, 1))

    def group(x):
        return {"n": int(x.size), "mean_kg": float(x.mean()) if x.size else None,
                "sd_kg": float(x.std(ddof=1)) if x.size > 1 else None}
    out = {"trips": rows, "noted": group(noted), "unnoted": group(plain), "noise_floor": floor,
           "declared_mean_kg": float(declared.mean()) if declared.size else None, "level": LEVEL}
    out["difference"] = welch(noted, plain) if noted.size > 1 and plain.size > 1 else None
    out["groups"] = [group_fit([t for t in trips if t.name in g], base, floor) for g in groups]
    return out


def group_fit(trips, base: CalibratedModel, floor: dict) -> dict:
    """One extra mass fitted jointly on `trips` (a group that shares a declared or suspected load)."""
    from ev_gym.errors import ConfigError

    if not trips:
        raise ConfigError("a trip group names no trip of this mass-check")
    f = fit_single(trips, base, "extra_mass")
    declared = [float(t.meta.extra_mass_kg) for t in trips]
    return {"trips": [t.name for t in trips], "fitted_kg": f["value"], "stderr_block_kg": f["stderr_block"],
            "declared_mean_kg": float(np.mean(declared)), **excess_interval(f["value"], f["stderr_block"], floor,
                                                                           len(trips))}


def _kg(value) -> str:
    return "n/a" if value is None else f"{value:.0f} kg"


def _interval(r: dict) -> str:
    if r.get("interval_kg") is None:
        return "n/a (needs two trips without a declared load)"
    lo, hi = r["interval_kg"]
    return f"{r['excess_kg']:+.0f} [{lo:+.0f}, {hi:+.0f}]"


def format_table(res: dict) -> str:
    """Markdown table of a mass_check result."""
    fl = res["noise_floor"]
    pct = f"{100 * res['level']:.0f} %"
    lines = [f"| trip | declared (kg) | fitted extra mass (kg) ± SE (block SE) | noise floor (kg) "
             f"| over the baseline, {pct} interval (kg) |", "|---|---|---|---|---|"]
    lines += [f"| {r['trip']} | {r['declared_kg']:.0f} | {r['fitted_kg']:.0f} ± {r['stderr_kg']:.0f} "
              f"({r['stderr_block_kg']:.0f}) | {_kg(fl['floor_kg'])} | {_interval(r)} |" for r in res["trips"]]
    n, u, d = res["noted"], res["unnoted"], res["difference"]
    lines += ["", f"noted trips (n={n['n']}): mean {_kg(n['mean_kg'])} (SD {_kg(n['sd_kg'])}); "
              f"un-noted (n={u['n']}): mean {_kg(u['mean_kg'])} (SD {_kg(u['sd_kg'])}); declared mean "
              f"{_kg(res['declared_mean_kg'])}",
              f"noise floor: SD {_kg(fl['floor_kg'])} of the forced fits on {fl['source']} (baseline "
              f"{_kg(fl['baseline_kg'])}), beside each trip's own SE"]
    if not d:
        lines.append("noted - un-noted: not computed (needs at least two trips with a declared extra load "
                     "and two without)")
    if d:
        lines.append(f"noted - un-noted: {d['diff']:.0f} kg, {100 * d['level']:.0f} % CI "
                     f"[{d['ci'][0]:.0f}, {d['ci'][1]:.0f}] (Welch, df {d['df']:.1f})")
    for g in res["groups"]:
        lines.append(f"group {', '.join(g['trips'])}: joint fit {g['fitted_kg']:.0f} kg; over the baseline "
                     f"{_interval(g)} ({pct}); declared mean {g['declared_mean_kg']:.0f} kg")
    return "\n".join(lines)
