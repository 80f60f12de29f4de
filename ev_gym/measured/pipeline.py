"""The calibration loop as a pipeline: prepare (replay the trips on the base, keep outliers out) ->
candidates (the library minus declared HVAC, noise scales) -> select (`selection.select`) -> attribute
(effects by importance, trade-offs, the calibrated model) -> report (`loop_report.LoopReport`). Each stage
hands the next a frozen record."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

from ev_gym.measured import effects as fx
from ev_gym.measured.calibrated_model import CalibratedModel
from ev_gym.measured.checks import heater_check, regen_torque_check
from ev_gym.measured.loop_report import (
    Ambiguity,
    EffectEntry,
    Excluded,
    ExcludedTrip,
    LoopReport,
    Metrics,
    SelectionRecord,
    SetMetrics,
    TradeoffPair,
    Tradeoffs,
    TripSets,
    Unexplained,
)
from ev_gym.measured.residuals import Scales, estimate_scales, structure
from ev_gym.measured.selection import Criteria, Prepared, Selection, fit, joint_covariance, select, sse_of
from ev_gym.measured.sources import regen_torque_note
from ev_gym.measured.uncertainty import magnitude_interval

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
    """What `run_loop` returns: the typed report (`LoopReport`; `.to_dict()` is what `ev-gym loop --report`
    writes), the calibrated model, the replays and the fit trips it used (outlier trips removed), and the
    selection behind the named effects."""

    report: LoopReport
    model: CalibratedModel
    replays: Replays
    trips: tuple
    selection: Selection


# -- stage 1: prepare ---------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True)
class PreparedSets:
    """The fit and held-out trips prepared for replays, their replays on the base model, and the fit trips
    kept out as outliers (`outlier_trips`)."""

    fit: Prepared
    holdout: Prepared
    before_fit: tuple
    before_holdout: tuple
    excluded: tuple[ExcludedTrip, ...]
    excluded_trips: Prepared | None


def outlier_trips(reps, crit: Criteria) -> list[ExcludedTrip]:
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
    return [ExcludedTrip(trip=r.trip_name, energy_error_frac=float(e), median_frac=med, limit_frac=limit,
                         reason="starting trip-energy error far from the other fit trips' (robust z > "
                                f"{crit.outlier_mad:g} MAD and > {crit.outlier_min_frac:g})")
            for r, e in zip(reps, err, strict=True) if abs(e - med) > limit]


def prepare(fit_trips, holdout_trips, base: CalibratedModel, crit: Criteria, progress, *,
            declared_loads: bool = False) -> PreparedSets:
    """Replay every trip on the base model (with each trip's declared extra load if `declared_loads`) and keep
    the outlier fit trips out."""
    dl = declared_loads
    prep, hold = Prepared(fit_trips, declared_loads=dl), Prepared(holdout_trips, declared_loads=dl)
    progress(f"replaying {len(prep.trips)} fit + {len(hold.trips)} holdout trips")
    before_fit, before_hold = prep.replays(base), hold.replays(base) if hold.trips else []
    excluded = outlier_trips(before_fit, crit)
    prep_out = None
    if excluded:
        progress(f"excluded from the fit (energy error far from the other fit trips'): "
                 f"{[(e.trip, round(e.energy_error_frac, 2)) for e in excluded]}")
        out = {e.trip for e in excluded}
        prep_out = Prepared([t for t in prep.trips if t.name in out], declared_loads=dl)
        prep = Prepared([t for t in prep.trips if t.name not in out], declared_loads=dl)
        before_fit = [r for r in before_fit if r.trip_name not in out]
    return PreparedSets(fit=prep, holdout=hold, before_fit=tuple(before_fit), before_holdout=tuple(before_hold),
                        excluded=tuple(excluded), excluded_trips=prep_out)


# -- stage 2: candidates ------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True)
class Candidates:
    """The effects the selection may name, those skipped (HVAC channel declared on every fit trip -> the
    channel), and the residual's noise scales on the base model."""

    names: tuple[str, ...]
    skipped: dict
    scales: Scales


def active_candidates(names, trips) -> tuple[list[str], dict]:
    """Drop the HVAC candidates whose measured channel every fit trip declares (they would be zero
    there); returns (candidates, {skipped name: channel})."""
    declared = fx.DECLARED_BY
    skipped = {n: declared[n] for n in names
               if n in declared and all(getattr(t, declared[n]) is not None for t in trips)}
    return [n for n in names if n not in skipped], skipped


def candidates_for(sets: PreparedSets, names, progress) -> Candidates:
    """The candidates among `names` (default: the whole library) and the noise scales."""
    names, skipped = active_candidates(names or [e.name for e in fx.LIBRARY], sets.fit.trips)
    if skipped:
        progress(f"not candidates (their measured channel is declared on every fit trip): {sorted(skipped)}")
    return Candidates(names=tuple(names), skipped=skipped, scales=estimate_scales(sets.before_fit))


# -- stage 3 is selection.select ----------------------------------------------------------------------------
# -- stage 4: attribute -------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True)
class Attribution:
    """The selection read as effects: named and tied entries by importance, their trade-offs, and the
    calibrated model (the joint fit folded in, then the battery thermal fit if any)."""

    named: tuple[EffectEntry, ...]
    ambiguous: tuple[Ambiguity, ...]
    tradeoffs: Tradeoffs
    model: CalibratedModel
    thermal: dict | None


def _effect_entries(sel, prep, base, scales, f=None) -> tuple[list[EffectEntry], list[EffectEntry]]:
    """Named and tied effects ordered by importance: the error reduction (share of the starting SSE)
    lost when each is dropped from the final joint fit (`f`, default the selection's)."""
    f = f or sel.fit
    if not sel.folded or f is None:
        return [], []
    tied = {n for a in sel.ambiguous for n in a["names"]}
    iv = magnitude_interval(f)
    entries = []
    for name in f.names:
        m = base
        for other in f.names:
            if other != name:
                m = m.with_effect(other, f.values[other])
        red = (sse_of(prep, m, scales) - f.sse) / sel.sse_start
        free = [p.name for p in fx.get(name).params if not p.fixed]
        entries.append(EffectEntry(name=name, parameters={k: f.values[name][k] for k in free},
                                   uncertainty={k: f.stderr[name][k] for k in free},
                                   error_reduction_frac=float(red), kind=fx.get(name).kind,
                                   signature=fx.get(name).signature, tied=name in tied,
                                   **_total(iv, name)))
    entries.sort(key=lambda e: -e.error_reduction_frac)
    return [e for e in entries if not e.tied], [e for e in entries if e.tied]


def _total(iv, name: str) -> dict:
    """EffectEntry's total-uncertainty fields of effect `name` from interval `iv`."""
    i = iv.names.index(name)
    lo, hi = iv.value[i] - iv.half_width[i], iv.value[i] + iv.half_width[i]
    return {"stderr_total": float(iv.stderr[i]), "interval_95": (float(lo), float(hi)),
            "floor_measured": iv.floor_measured}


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


def _pairs(j: dict, names, in_model: bool) -> list[TradeoffPair]:
    """Pairs of `names` in joint fit `j` that trade against each other (TRADEOFF_CORR, TRADEOFF_SHIFT_SE)."""
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            r = j["corr"][a][b]
            shift = {a: -r * _z_of(b, j), b: -r * _z_of(a, j)}
            if abs(r) < TRADEOFF_CORR or min(abs(shift[a]), abs(shift[b])) < TRADEOFF_SHIFT_SE:
                continue
            out.append(TradeoffPair(
                names=(a, b), correlation=r, values={a: j["value"][a], b: j["value"][b]},
                joint_stderr={a: j["se"][a], b: j["se"][b]}, shift_se_if_other_dropped=shift, in_model=in_model,
                note=f"{a} and {b} trade against each other on these trips (correlation {r:+.2f}): dropping "
                     f"either moves the other by >= {min(abs(shift[a]), abs(shift[b])):.1f} of its standard "
                     "errors; each is known only jointly with the other"))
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


def tradeoffs(sel: Selection, prep, base, scales, crit: Criteria) -> Tradeoffs:
    """Joint uncertainty of the effects in the model and their trade-offs (TRADEOFF_CORR, TRADEOFF_SHIFT_SE).
    Pairs come from the calibrated model's joint fit (in_model true) and from refitting it with each step's
    best passing rival added (in_model false: the values are those of that joint fit, not the model's)."""
    if not sel.folded:
        return Tradeoffs(correlation={}, stderr={})
    f = sel.fit
    j = _joint(prep, base, f, scales)
    pairs = _pairs(j, f.names, True) if len(f.names) > 1 else []
    for rival in rivals(sel, crit):
        f2 = fit(prep, base, [*f.names, rival], scales, init=f.values)
        j2 = _joint(prep, base, f2, scales)
        pairs += [p for p in _pairs(j2, f2.names, False) if rival in p.names]
    return Tradeoffs(correlation=j["corr"], stderr=j["stderr"], pairs=tuple(pairs))


def attribute(sets: PreparedSets, cands: Candidates, sel: Selection, base: CalibratedModel, crit: Criteria, *,
              thermal: bool, progress) -> Attribution:
    """Entries, trade-offs and the calibrated model of a selection (and the battery thermal fit)."""
    prep, scales = sets.fit, cands.scales
    named, tied = _effect_entries(sel, prep, base, scales)
    trade = tradeoffs(sel, prep, base, scales, crit)
    named = [dataclasses.replace(e, tradeoff_with=tuple(sorted(
        {n for p in trade.pairs if e.name in p.names for n in p.names} - {e.name}))) for e in named]
    ambiguous = tuple(Ambiguity(names=tuple(a["names"]), dbic=tuple(a["dbic"]), fit_in_model=tuple(tied))
                      for a in sel.ambiguous)
    model = sel.fit.model if sel.folded else base
    traded = sorted({n for p in trade.pairs if p.in_model for n in p.names})
    if traded and not crit.adopt_tradeoffs:
        # compensating effects are reported with their joint interval and not adopted; the rest is refitted
        progress(f"not adopted (they compensate each other): {traded}")
        joint = {e.name: e for e in named if e.name in traded}
        ambiguous += tuple(Ambiguity(names=tuple(p.names), dbic=(), fit_in_model=tuple(joint[n] for n in p.names
                                                                                       if n in joint),
                                     correlation=p.correlation, adopted=False)
                           for p in trade.pairs if p.in_model)
        keep = [n for n in sel.fit.names if n not in traded]
        refit = fit(prep, base, keep, scales, init=sel.fit.values) if keep else None
        model = refit.model if refit is not None else base
        named = [e for e in _effect_entries(sel, prep, base, scales, refit)[0]] if refit is not None else []
    thermal_block = None
    if thermal and any(t.battery_temp_c is not None for t in prep.trips):
        progress("fitting the lumped battery thermal model")
        th = fit_thermal(prep.trips, model, holdout=sets.holdout.trips, declared_loads=prep.declared_loads)
        model = th.pop("model")
        thermal_block = th
    return Attribution(named=tuple(named), ambiguous=ambiguous, tradeoffs=trade, model=model, thermal=thermal_block)


# -- stage 5: report ----------------------------------------------------------------------------------------
def _unexplained(sel: Selection, sets: PreparedSets, after_fit) -> Unexplained:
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
    return Unexplained(structured=sel.structured, structured_excess_frac=sel.structured_excess_frac,
                       explained_frac=sel.explained_frac, partial_candidates=tuple(sel.partial),
                       periodic=tuple(sel.periodic), note=note,
                       residual_structure_before=structure(sets.before_fit, sets.fit.trips),
                       residual_structure_after=structure(after_fit, sets.fit.trips))


def report(sets: PreparedSets, cands: Candidates, sel: Selection, att: Attribution, base: CalibratedModel,
           crit: Criteria, *, input_trips, t0: float, progress) -> LoopResult:
    """Re-run with the calibrated model and write everything down."""
    prep, hold, model = sets.fit, sets.holdout, att.model
    progress("re-running with the calibrated model")
    after_fit, after_hold = prep.replays(model), hold.replays(model) if hold.trips else []
    excluded = Excluded()
    if sets.excluded:
        excluded = Excluded(trips=sets.excluded, before=Metrics.of(sets.excluded_trips.replays(base)),
                            after=Metrics.of(sets.excluded_trips.replays(model)))
    all_trips = [*prep.trips, *hold.trips]
    rep = LoopReport(
        before=SetMetrics(fit=Metrics.of(sets.before_fit), holdout=Metrics.of(sets.before_holdout)),
        after=SetMetrics(fit=Metrics.of(after_fit), holdout=Metrics.of(after_hold)),
        effects=att.named, ambiguous=att.ambiguous, tradeoffs=att.tradeoffs, excluded=excluded,
        unexplained=_unexplained(sel, sets, after_fit), battery_temperature=att.thermal,
        heater_check={"fit": heater_check(model, prep.trips, declared_loads=prep.declared_loads),
                      "holdout": heater_check(model, hold.trips, declared_loads=prep.declared_loads)},
        regen_torque_check=regen_torque_check(model, all_trips),
        selection=SelectionRecord(criteria=dataclasses.asdict(crit), scales=cands.scales.to_dict(),
                                  candidates=cands.names, skipped_declared=cands.skipped,
                                  sse_start=sel.sse_start, sse_end=sel.sse_end, n=sel.n,
                                  n_eff_start=sel.n_eff_start, steps=tuple(sel.steps)),
        trips=TripSets(fit=tuple(t.name for t in prep.trips), holdout=tuple(t.name for t in hold.trips),
                       withheld=tuple(sorted({w for t in all_trips for w in t.withheld})),
                       grade_source={t.name: t.grade_source for t in all_trips},
                       declared_loads_kg={t.name: float(t.meta.extra_mass_kg) for t in all_trips
                                          if t.meta.extra_mass_kg},
                       declared_loads_applied=prep.declared_loads),
        model=model.to_dict()["model"], aux_effects=tuple(model.to_dict()["aux_effects"]),
        elapsed_s=time.perf_counter() - t0,
        input_warnings=tuple(w for t in input_trips for w in getattr(t, "warnings", ())))
    # source notes of calibrated config values, for a config file's provenance (measured.sources)
    rep = dataclasses.replace(rep, sources=tuple(n for n in (regen_torque_note(rep),) if n is not None))
    return LoopResult(report=rep, model=model, trips=tuple(prep.trips), selection=sel,
                      replays=Replays(before=list(sets.before_fit), after=after_fit,
                                      before_holdout=list(sets.before_holdout), after_holdout=after_hold))


def run_loop(fit_trips, holdout_trips=(), *, base: CalibratedModel, candidates=None,
             criteria: Criteria | None = None, thermal: bool = True, declared_loads: bool = False,
             progress=print) -> LoopResult:
    """Run the loop: prepare -> candidates -> select -> attribute -> report, each stage handing the next a
    frozen record. Returns the typed report, the calibrated model and the replays.

    thermal: also fit the lumped battery thermal model (heat capacity, UA) on the fit trips that have a
    battery temperature channel and fold it into the model (report block "battery_temperature").
    declared_loads: replay every trip with its declared extra load (notes such as '+70 kg') in the vehicle
    mass; off by default (the shipped i3_tum was calibrated without: its fit trips B22-B24 carry +60..+80 kg)."""
    t0 = time.perf_counter()
    crit = criteria or Criteria()
    sets = prepare(fit_trips, holdout_trips, base, crit, progress, declared_loads=declared_loads)
    cands = candidates_for(sets, candidates, progress)
    progress(f"selecting effects among {len(cands.names)} candidates")
    sel = select(sets.fit, base, cands.scales, list(cands.names), criteria=crit, progress=progress)
    att = attribute(sets, cands, sel, base, crit, thermal=thermal, progress=progress)
    return report(sets, cands, sel, att, base, crit, input_trips=(*fit_trips, *holdout_trips), t0=t0,
                  progress=progress)


def fit_single(trips, base: CalibratedModel, name: str) -> dict:
    """Forced fit of one named effect (e.g. extra_mass on one trip, or jointly on several): value, standard
    error (Jacobian, inflated for autocorrelation) and block-sandwich standard error (selection.block_stderr)
    of its magnitude, and the number of time blocks behind the latter."""
    prep = Prepared(trips)
    scales = estimate_scales(prep.replays(base))
    f = fit(prep, base, [name], scales)
    mag = fx.get(name).magnitude.name
    return {"value": f.values[name][mag], "stderr": f.stderr[name][mag],
            "stderr_block": f.stderr_block[name][mag], "n_blocks": f.n_blocks}


def fit_thermal(trips, base: CalibratedModel, *, holdout=(), declared_loads: bool = False) -> dict:
    """Lumped battery thermal model: RMSE (K) of battery temperature before (the config's thermal
    parameters, mode 'lumped') and after fitting heat_capacity_j_per_k and ua_ambient_w_per_k on `trips`
    (those with a battery_temp channel), on the fit and the held-out trips; SEs inflated by n/n_eff."""
    from ev_gym.measured.residuals import effective_n

    trips = [t for t in trips if t.battery_temp_c is not None]
    holdout = [t for t in holdout if t.battery_temp_c is not None]
    prep, hold = Prepared(trips, declared_loads=declared_loads), Prepared(holdout, declared_loads=declared_loads)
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
