"""The calibration loop: replay -> residual -> attribution -> fit -> errors before and after."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

from ev_gym.measured import effects as fx
from ev_gym.measured.checks import heater_check, regen_torque_check
from ev_gym.measured.model import CalibratedModel
from ev_gym.measured.residuals import estimate_scales, metrics, structure
from ev_gym.measured.selection import Criteria, Prepared, Selection, fit, joint_covariance, select, sse_of
from ev_gym.measured.sources import regen_torque_note

# Trade-off (ambiguity) between two effects a, b fitted jointly: their estimates correlate (|corr| >=
# TRADEOFF_CORR: the variance of each is at least doubled by the other's presence) AND each substitutes for the
# other: fixing b at its null instead of fitting it moves a by -corr * z_b of a's standard errors (the
# conditional mean of a Gaussian), and vice versa, both by >= TRADEOFF_SHIFT_SE. Such a pair is reported with
# its joint values and uncertainty: the trips say "a, or b, or both", not which.
TRADEOFF_CORR = 0.7
TRADEOFF_SHIFT_SE = 2.0


class Replays(NamedTuple):
    """Replays (`replay.Replay`, one per trip) of the fit and held-out trips with the base model (before)
    and the calibrated model (after)."""

    before: list
    after: list
    before_holdout: list
    after_holdout: list


@dataclass(frozen=True, slots=True, kw_only=True)
class LoopResult:
    """What `run_loop` returns: the JSON-ready report (a plain dict built from the parts below; what
    `ev-gym loop --report` writes), the calibrated model, the replays and the fit trips it used (outlier
    trips removed), and the selection behind the named effects."""

    report: dict
    model: CalibratedModel
    replays: Replays
    trips: tuple
    selection: Selection


def _effect_entries(sel, prep, base, scales):
    """Named (and tied) effects ordered by importance: the error reduction (share of the starting SSE)
    lost when each is dropped from the final joint fit."""
    f = sel.fit
    if not sel.folded:
        return [], []
    tied = {n for a in sel.ambiguous for n in a["names"]}
    entries = []
    for name in f.names:
        m = base
        for other in f.names:
            if other != name:
                m = m.with_effect(other, f.values[other])
        red = (sse_of(prep, m, scales) - f.sse) / sel.sse_start
        free = [p.name for p in fx.get(name).params if not p.fixed]
        entries.append({"name": name, "parameters": {k: f.values[name][k] for k in free},
                        "uncertainty": {k: f.stderr[name][k] for k in free},
                        "error_reduction_frac": float(red), "kind": fx.get(name).kind,
                        "signature": fx.get(name).signature, "tied": name in tied})
    entries.sort(key=lambda e: -e["error_reduction_frac"])
    named = [e for e in entries if not e["tied"]]
    ambiguous = [{**a, "fit_in_model": [e for e in entries if e["tied"]]} for a in sel.ambiguous]
    return named, ambiguous


def _joint(prep, base, f, scales) -> dict:
    """Magnitudes, joint SEs and correlations of the effects of fit `f` (selection.joint_covariance)."""
    free, cov = joint_covariance(prep, base, f, scales)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    idx = {n: free.index((n, fx.get(n).magnitude.name)) for n in f.names}

    def corr(a, b):
        d = se[idx[a]] * se[idx[b]]
        return float(cov[idx[a], idx[b]] / d) if d > 0 else 0.0

    return {"value": {n: f.values[n][fx.get(n).magnitude.name] for n in f.names},
            "se": {n: float(se[idx[n]]) for n in f.names},
            "stderr": {n: {p: float(se[i]) for i, (m, p) in enumerate(free) if m == n} for n in f.names},
            "corr": {a: {b: corr(a, b) for b in f.names if b != a} for a in f.names}}


def _pairs(j: dict, names, in_model: bool) -> list[dict]:
    """Pairs of `names` in joint fit `j` that trade against each other (TRADEOFF_CORR, TRADEOFF_SHIFT_SE)."""
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            r = j["corr"][a][b]
            shift = {a: -r * _z_of(b, j), b: -r * _z_of(a, j)}
            if abs(r) < TRADEOFF_CORR or min(abs(shift[a]), abs(shift[b])) < TRADEOFF_SHIFT_SE:
                continue
            out.append({"names": [a, b], "correlation": r, "values": {a: j["value"][a], b: j["value"][b]},
                        "joint_stderr": {a: j["se"][a], b: j["se"][b]}, "shift_se_if_other_dropped": shift,
                        "in_model": in_model,
                        "note": f"{a} and {b} trade against each other on these trips (correlation {r:+.2f}): "
                                f"dropping either moves the other by >= {min(abs(shift[a]), abs(shift[b])):.1f} of "
                                f"its standard errors; each is known only jointly with the other"})
    return out


def _z_of(name: str, j: dict) -> float:
    mag = fx.get(name).magnitude
    null = mag.null if mag.lower <= mag.null <= mag.upper else None
    if null is None or j["se"][name] <= 0:
        return 0.0            # a cap ('no cap' outside its bounds) has no null to drop to
    return (j["value"][name] - null) / j["se"][name]


def rivals(sel: Selection, crit: Criteria) -> list[str]:
    """Per naming step, the best other candidate that passed both bars (dBIC, z) and is not in the model."""
    names = set(sel.fit.names) if sel.fit is not None else set()
    out = []
    for step in sel.steps[: len(sel.chosen)]:
        ok = [t["name"] for t in step["trials"] if t["dbic"] < -crit.bic_min and t["z"] >= crit.min_z
              and t["name"] not in names and t["name"] not in out]
        if ok:
            out.append(ok[0])
    return out


def tradeoffs(sel: Selection, prep, base, scales, crit: Criteria) -> dict:
    """Joint uncertainty of the effects in the model and their trade-offs (TRADEOFF_CORR, TRADEOFF_SHIFT_SE):
    {"correlation": {effect: {other: corr}}, "stderr": {effect: {param: joint SE}}, "pairs": [...]}. Pairs
    come from the calibrated model's joint fit (in_model true) and from refitting it with each step's best
    passing rival added (in_model false: the values are those of that joint fit, not the model's)."""
    if not sel.folded:
        return {"correlation": {}, "stderr": {}, "pairs": []}
    f = sel.fit
    j = _joint(prep, base, f, scales)
    pairs = _pairs(j, f.names, True) if len(f.names) > 1 else []
    for rival in rivals(sel, crit):
        f2 = fit(prep, base, [*f.names, rival], scales, init=f.values)
        j2 = _joint(prep, base, f2, scales)
        pairs += [p for p in _pairs(j2, f2.names, False) if rival in p["names"]]
    return {"correlation": j["corr"], "stderr": j["stderr"], "pairs": pairs}


def outlier_trips(reps, crit: Criteria) -> list[dict]:
    """Fit trips whose starting trip-energy error (pred - meas)/meas lies more than `crit.outlier_mad`
    scaled MADs AND more than `crit.outlier_min_frac` from the fit set's median (>= 4 trips): data the
    model cannot be reconciled with (e.g. TUM TripA06, whose heater channel claims 5.3 kW of its 5.7 kW
    battery draw while driving 46 km), kept out of the fit and reported."""
    if len(reps) < 4 or crit.outlier_mad <= 0:
        return []
    err = np.array([(np.sum(r.pred["battery_power_w"]) - np.sum(r.meas["battery_power_w"]))
                    / np.sum(r.meas["battery_power_w"]) for r in reps])
    med = float(np.median(err))
    mad = 1.4826 * float(np.median(np.abs(err - med)))
    limit = max(crit.outlier_mad * mad, crit.outlier_min_frac)
    return [{"trip": r.trip_name, "energy_error_frac": float(e), "median_frac": med, "limit_frac": limit,
             "reason": "starting trip-energy error far from the other fit trips' (robust z > "
                       f"{crit.outlier_mad:g} MAD and > {crit.outlier_min_frac:g})"}
            for r, e in zip(reps, err, strict=True) if abs(e - med) > limit]


def active_candidates(names, trips) -> tuple[list[str], dict]:
    """Drop the HVAC candidates whose measured channel every fit trip declares (they would be zero
    there); returns (candidates, {skipped name: channel})."""
    declared = fx.DECLARED_BY
    skipped = {n: declared[n] for n in names
               if n in declared and all(getattr(t, declared[n]) is not None for t in trips)}
    return [n for n in names if n not in skipped], skipped


def run_loop(fit_trips, holdout_trips=(), *, base: CalibratedModel, candidates=None,
             criteria: Criteria | None = None, thermal: bool = True, progress=print) -> LoopResult:
    """Run the loop; returns the report (JSON-ready dict), the calibrated model and the replays.

    thermal: also fit the lumped battery thermal model (heat capacity, UA) on the fit trips that have a
    battery temperature channel and fold it into the model (report block "battery_temperature")."""
    t0 = time.perf_counter()
    crit = criteria or Criteria()
    prep, hold = Prepared(fit_trips), Prepared(holdout_trips)
    progress(f"replaying {len(prep.trips)} fit + {len(hold.trips)} holdout trips")
    before_fit, before_hold = prep.replays(base), hold.replays(base) if hold.trips else []
    excluded = outlier_trips(before_fit, crit)
    if excluded:
        progress(f"excluded from the fit (energy error far from the other fit trips'): "
                 f"{[(e['trip'], round(e['energy_error_frac'], 2)) for e in excluded]}")
        out = {e["trip"] for e in excluded}
        prep_out = Prepared([t for t in prep.trips if t.name in out])
        prep = Prepared([t for t in prep.trips if t.name not in out])
        before_fit = [r for r in before_fit if r.trip_name not in out]
    candidates, skipped = active_candidates(candidates or [e.name for e in fx.LIBRARY], prep.trips)
    if skipped:
        progress(f"not candidates (their measured channel is declared on every fit trip): {sorted(skipped)}")
    scales = estimate_scales(before_fit)
    progress(f"selecting effects among {len(candidates)} candidates")
    sel = select(prep, base, scales, candidates, criteria=crit, progress=progress)
    model = sel.fit.model if sel.folded else base
    named, ambiguous = _effect_entries(sel, prep, base, scales)
    trade = tradeoffs(sel, prep, base, scales, crit)
    for e in named:
        e["tradeoff_with"] = sorted({n for p in trade["pairs"] if e["name"] in p["names"] for n in p["names"]}
                                    - {e["name"]})
    thermal_block = None
    if thermal and any(t.battery_temp_c is not None for t in prep.trips):
        progress("fitting the lumped battery thermal model")
        th = fit_thermal(prep.trips, model, holdout=hold.trips)
        model = th.pop("model")
        thermal_block = th
    progress("re-running with the calibrated model")
    after_fit, after_hold = prep.replays(model), hold.replays(model) if hold.trips else []
    if excluded:
        excluded_block = {"trips": excluded, "before": metrics(prep_out.replays(base)),
                          "after": metrics(prep_out.replays(model))}
    else:
        excluded_block = {"trips": [], "before": {}, "after": {}}
    if sel.structured:
        per = sel.periodic
        note = "residual left above the noise floor that no candidate explains"
        if per:
            note += (f"; a periodic load the library has no model for (~{per[0]['period_s']:.0f} s on "
                     f"{per[0]['trip']}, p {per[0]['p_value']:.1g})")
        if sel.partial:
            note += (f"; candidates {list(sel.partial)} fit only part of it (explained share "
                     f"{sel.explained_frac:.0%}) and are not named")
    else:
        note = "residual at the noise floor"
    report = {
        "before": {"fit": metrics(before_fit), "holdout": metrics(before_hold)},
        "after": {"fit": metrics(after_fit), "holdout": metrics(after_hold)},
        "effects": named,
        "ambiguous": ambiguous,
        "tradeoffs": trade,
        "excluded": excluded_block,
        "unexplained": {
            "structured": sel.structured,
            "structured_excess_frac": sel.structured_excess_frac,
            "explained_frac": sel.explained_frac,
            "partial_candidates": list(sel.partial),
            "periodic": list(sel.periodic),
            "note": note,
            "residual_structure_before": structure(before_fit, prep.trips),
            "residual_structure_after": structure(after_fit, prep.trips),
        },
        "battery_temperature": thermal_block,
        "heater_check": {"fit": heater_check(model, prep.trips), "holdout": heater_check(model, hold.trips)},
        "regen_torque_check": regen_torque_check(model, [*prep.trips, *hold.trips]),
        "selection": {"criteria": dataclasses.asdict(crit), "scales": scales.to_dict(),
                      "candidates": candidates, "skipped_declared": skipped,
                      "sse_start": sel.sse_start, "sse_end": sel.sse_end, "n": sel.n,
                      "n_eff_start": sel.n_eff_start, "steps": list(sel.steps)},
        "trips": {"fit": [t.name for t in prep.trips], "holdout": [t.name for t in hold.trips],
                  "withheld": sorted({w for t in [*prep.trips, *hold.trips] for w in t.withheld}),
                  "grade_source": {t.name: t.grade_source for t in [*prep.trips, *hold.trips]}},
        "model": model.to_dict()["model"],
        "aux_effects": model.to_dict()["aux_effects"],
        "elapsed_s": time.perf_counter() - t0,
    }
    report["input_warnings"] = [w for t in (*fit_trips, *holdout_trips) for w in getattr(t, "warnings", ())]
    # source notes of calibrated config values, for a config file's provenance (measured.sources)
    report["sources"] = [n for n in (regen_torque_note(report),) if n is not None]
    return LoopResult(report=report, model=model, trips=tuple(prep.trips), selection=sel,
                      replays=Replays(before=before_fit, after=after_fit, before_holdout=before_hold,
                                      after_holdout=after_hold))


def fit_single(trips, base: CalibratedModel, name: str) -> dict:
    """Forced fit of one named effect (e.g. extra_mass on one trip), value and standard error."""
    prep = Prepared(trips)
    scales = estimate_scales(prep.replays(base))
    f = fit(prep, base, [name], scales)
    mag = fx.get(name).magnitude.name
    return {"value": f.values[name][mag], "stderr": f.stderr[name][mag]}


def fit_thermal(trips, base: CalibratedModel, *, holdout=()) -> dict:
    """Lumped battery thermal model: RMSE (K) of battery temperature before (the config's thermal
    parameters, mode 'lumped') and after fitting heat_capacity_j_per_k and ua_ambient_w_per_k on `trips`
    (those with a battery_temp channel), on the fit and the held-out trips; SEs inflated by n/n_eff."""
    from ev_gym.measured.residuals import effective_n

    trips = [t for t in trips if t.battery_temp_c is not None]
    holdout = [t for t in holdout if t.battery_temp_c is not None]
    prep, hold = Prepared(trips), Prepared(holdout)
    cfg0 = dataclasses.replace(base.config, thermal=dataclasses.replace(base.config.thermal, mode="lumped"))

    def model_for(x):
        th = dataclasses.replace(cfg0.thermal, heat_capacity_j_per_k=float(x[0]) * 1e5,
                                 ua_ambient_w_per_k=float(x[1]))
        return CalibratedModel(config=dataclasses.replace(cfg0, thermal=th), aux_effects=base.aux_effects)

    def segs(p, x):
        return [r.residual("battery_temp_c")[::10] for r in p.replays(model_for(x))]

    def rmse(p, x):
        if not p.trips:
            return None
        r = np.concatenate([r.residual("battery_temp_c") for r in p.replays(model_for(x))])
        return float(np.sqrt(np.mean(r**2)))

    x0 = np.array([cfg0.thermal.heat_capacity_j_per_k / 1e5, cfg0.thermal.ua_ambient_w_per_k])
    sol = least_squares(lambda x: np.concatenate(segs(prep, x)), x0, bounds=([0.2, 0.1], [20.0, 500.0]),
                        diff_step=1e-3, max_nfev=60)
    n = sol.fun.size
    n_eff = effective_n(segs(prep, sol.x))
    cov = np.linalg.pinv(sol.jac.T @ sol.jac) * (sol.fun @ sol.fun) / max(n - 2, 1) * n / max(n_eff - 2, 1.0)
    return {"rmse_before_k": rmse(prep, x0), "rmse_after_k": rmse(prep, sol.x),
            "holdout_rmse_before_k": rmse(hold, x0), "holdout_rmse_after_k": rmse(hold, sol.x),
            "heat_capacity_j_per_k": float(sol.x[0] * 1e5), "heat_capacity_stderr": float(np.sqrt(cov[0, 0]) * 1e5),
            "ua_ambient_w_per_k": float(sol.x[1]), "ua_ambient_stderr": float(np.sqrt(cov[1, 1])),
            "trips": [t.name for t in trips], "holdout_trips": [t.name for t in holdout],
            "model": model_for(sol.x)}
