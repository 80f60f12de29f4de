"""What the loop says about mass: a forced single-trip fit of `extra_mass` (kg) on each trip, on top of a
calibrated model, compared between trips with a declared extra load (overview notes such as '+70 kg') and
trips without one. The honest real-data test of the extra_mass effect (docs/calibration.md section 3)."""

from __future__ import annotations

import numpy as np
from scipy import stats

from ev_gym.measured.calibrated_model import CalibratedModel
from ev_gym.measured.pipeline import fit_single


def welch(a: np.ndarray, b: np.ndarray, level: float = 0.95) -> dict:
    """Difference of means a - b with Welch's t interval (unequal variances)."""
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = float(np.sqrt(va + vb))
    df = float((va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1)))
    half = float(stats.t.ppf(0.5 + level / 2, df)) * se
    diff = float(a.mean() - b.mean())
    return {"diff": diff, "se": se, "df": df, "ci": [diff - half, diff + half], "level": level}


def mass_check(trips, base: CalibratedModel) -> dict:
    """Per trip: fitted extra mass (kg) +- SE and the declared extra mass; per group (declared > 0 or not):
    mean and SD of the fitted values; the noted-minus-unnoted difference (Welch CI) against the mean
    declared extra mass. Needs at least two trips in each group for the difference."""
    rows = []
    for t in trips:
        f = fit_single([t], base, "extra_mass")
        rows.append({"trip": t.name, "fitted_kg": f["value"], "stderr_kg": f["stderr"],
                     "declared_kg": float(t.meta.extra_mass_kg), "note": t.meta.note})
    noted = np.array([r["fitted_kg"] for r in rows if r["declared_kg"] > 0])
    plain = np.array([r["fitted_kg"] for r in rows if r["declared_kg"] <= 0])
    declared = np.array([r["declared_kg"] for r in rows if r["declared_kg"] > 0])

    def group(x):
        return {"n": int(x.size), "mean_kg": float(x.mean()) if x.size else None,
                "sd_kg": float(x.std(ddof=1)) if x.size > 1 else None}
    out = {"trips": rows, "noted": group(noted), "unnoted": group(plain),
           "declared_mean_kg": float(declared.mean()) if declared.size else None}
    out["difference"] = welch(noted, plain) if noted.size > 1 and plain.size > 1 else None
    return out


def _kg(value) -> str:
    return "n/a" if value is None else f"{value:.0f} kg"


def format_table(res: dict) -> str:
    """Markdown table of a mass_check result."""
    lines = ["| trip | declared (kg) | fitted extra mass (kg) |", "|---|---|---|"]
    lines += [f"| {r['trip']} | {r['declared_kg']:.0f} | {r['fitted_kg']:.0f} ± {r['stderr_kg']:.0f} |"
              for r in res["trips"]]
    n, u, d = res["noted"], res["unnoted"], res["difference"]
    lines += ["", f"noted trips (n={n['n']}): mean {_kg(n['mean_kg'])} (SD {_kg(n['sd_kg'])}); "
              f"un-noted (n={u['n']}): mean {_kg(u['mean_kg'])} (SD {_kg(u['sd_kg'])}); declared mean "
              f"{_kg(res['declared_mean_kg'])}"]
    if not d:
        lines.append("noted - un-noted: not computed (needs at least two trips with a declared extra load "
                     "and two without)")
    if d:
        lines.append(f"noted - un-noted: {d['diff']:.0f} kg, {100 * d['level']:.0f} % CI "
                     f"[{d['ci'][0]:.0f}, {d['ci'][1]:.0f}] (Welch, df {d['df']:.1f})")
    return "\n".join(lines)
