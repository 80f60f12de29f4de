"""The calibration loop's typed report (`LoopReport`): frozen records handed from the pipeline's stages
(`ev_gym.measured.pipeline`) to its readers (the command, the Markdown report, `write_config`, `sources`).
A dict only when JSON is written (`LoopReport.to_dict`; the keys are the field names).

Units are in the field names; energy errors are (predicted - measured) / measured."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ev_gym.measured.residuals import metrics


@dataclass(frozen=True, slots=True, kw_only=True)
class Metrics:
    """Errors of the replays of one trip set (`residuals.metrics`)."""

    energy_error_frac: float                  # pooled over the set
    energy_error_abs_mean_frac: float         # mean |per-trip error|
    energy_error_frac_per_trip: dict          # trip -> error
    power_rmse_w: float                       # 1 Hz battery power
    soc_mae_pct: float
    voltage_rmse_v: float
    battery_temp_rmse_k: float | None
    n_trips: int

    @classmethod
    def of(cls, replays) -> Metrics | None:
        """Metrics of `replays` (`replay.Replay`), None for an empty set."""
        d = metrics(replays)
        return cls(**d) if d else None


@dataclass(frozen=True, slots=True, kw_only=True)
class SetMetrics:
    """Metrics of the fit and the held-out trips (None: no such trips)."""

    fit: Metrics | None
    holdout: Metrics | None


@dataclass(frozen=True, slots=True, kw_only=True)
class EffectEntry:
    """A named (or tied) effect of the final joint fit: its free parameters with standard errors, and the
    error reduction (share of the starting SSE) lost when it is dropped from that fit."""

    name: str
    parameters: dict                          # free parameter -> value (units in the names)
    uncertainty: dict                         # free parameter -> standard error
    error_reduction_frac: float
    kind: str
    signature: str
    tied: bool
    tradeoff_with: tuple[str, ...] = ()
    # the magnitude's total uncertainty (uncertainty.magnitude_interval: block sandwich + trip floor / n trips)
    stderr_total: float | None = None
    interval_95: tuple[float, float] | None = None
    floor_measured: bool = False


@dataclass(frozen=True, slots=True, kw_only=True)
class Ambiguity:
    """A tied step (candidates whose dBIC are within `Criteria.tie_bic`; none named, their joint fit folded) or,
    with `Criteria.adopt_tradeoffs` false, a pair of effects whose fitted values compensate each other
    (reported with their joint fit, not adopted)."""

    names: tuple[str, ...]
    dbic: tuple[float, ...]
    fit_in_model: tuple[EffectEntry, ...] = ()   # their joint fit (values, interval_95 of each magnitude)
    correlation: float | None = None             # of a compensating pair (Criteria.adopt_tradeoffs false)
    adopted: bool = True                         # whether the joint fit is folded into the model


@dataclass(frozen=True, slots=True, kw_only=True)
class TradeoffPair:
    """Two effects that trade against each other in a joint fit (pipeline.TRADEOFF_CORR, TRADEOFF_SHIFT_SE)."""

    names: tuple[str, str]
    correlation: float
    values: dict                              # effect -> magnitude in that joint fit
    joint_stderr: dict                        # effect -> joint standard error of the magnitude
    shift_se_if_other_dropped: dict
    in_model: bool                            # from the calibrated model's own fit (else: with a rival added)
    note: str


@dataclass(frozen=True, slots=True, kw_only=True)
class Tradeoffs:
    """Joint correlations and standard errors of the effects in the model, and the trading pairs."""

    correlation: dict                         # effect -> {other: corr}
    stderr: dict                              # effect -> {param: joint SE}
    pairs: tuple[TradeoffPair, ...] = ()


@dataclass(frozen=True, slots=True, kw_only=True)
class ExcludedTrip:
    """A fit trip kept out of the fit (`pipeline.outlier_trips`)."""

    trip: str
    energy_error_frac: float
    median_frac: float
    limit_frac: float
    reason: str


@dataclass(frozen=True, slots=True, kw_only=True)
class Excluded:
    """The excluded trips with their metrics on the base (before) and the calibrated model (after)."""

    trips: tuple[ExcludedTrip, ...] = ()
    before: Metrics | None = None
    after: Metrics | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class Unexplained:
    """The residual's state after selection (selection.Selection) and its correlation with drivers."""

    structured: bool
    structured_excess_frac: float
    explained_frac: float
    partial_candidates: tuple[str, ...]
    periodic: tuple[dict, ...]
    note: str
    residual_structure_before: dict
    residual_structure_after: dict


@dataclass(frozen=True, slots=True, kw_only=True)
class SelectionRecord:
    """How the effects were selected: criteria, noise scales, candidates, SSEs and every step's trials."""

    criteria: dict
    scales: dict
    candidates: tuple[str, ...]
    skipped_declared: dict                    # HVAC candidate -> the channel every fit trip declares
    sse_start: float
    sse_end: float
    n: float
    n_eff_start: float
    steps: tuple[dict, ...]


@dataclass(frozen=True, slots=True, kw_only=True)
class TripSets:
    """Which trips the loop used, which channels were withheld and where each trip's grade came from."""

    fit: tuple[str, ...]
    holdout: tuple[str, ...]
    withheld: tuple[str, ...]
    grade_source: dict
    declared_loads_kg: dict = dataclasses.field(default_factory=dict)   # trip -> declared extra load (kg)
    declared_loads_applied: bool = False       # whether the replays carried them (run_loop declared_loads)


@dataclass(frozen=True, slots=True, kw_only=True)
class SourceNote:
    """Evidence for a calibrated config value (`sources`), text a config file's provenance can carry."""

    key: str                                  # "section.field"
    value: float
    stderr: float
    text: str
    measured_floor_nm: float | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class LoopReport:
    """What one loop run found (the JSON of `ev-gym loop --report` is `to_dict()`)."""

    before: SetMetrics
    after: SetMetrics
    effects: tuple[EffectEntry, ...]
    ambiguous: tuple[Ambiguity, ...]
    tradeoffs: Tradeoffs
    excluded: Excluded
    unexplained: Unexplained
    battery_temperature: dict | None          # the lumped battery thermal fit (pipeline.fit_thermal)
    heater_check: dict                        # {"fit": checks.heater_check, "holdout": ...}
    regen_torque_check: dict | None
    selection: SelectionRecord
    trips: TripSets
    model: dict                               # the calibrated config (ev_gym.config.config_to_dict)
    aux_effects: tuple[dict, ...]
    elapsed_s: float
    input_warnings: tuple[str, ...] = ()
    sources: tuple[SourceNote, ...] = ()

    def effect(self, name: str) -> EffectEntry | None:
        """The named effect `name`, None if it was not named."""
        return next((e for e in self.effects if e.name == name), None)

    def to_dict(self) -> dict:
        """JSON-ready dict (empty metrics as {})."""
        d = dataclasses.asdict(self)
        for key in ("before", "after"):
            d[key] = {k: v or {} for k, v in d[key].items()}
        d["excluded"]["before"] = d["excluded"]["before"] or {}
        d["excluded"]["after"] = d["excluded"]["after"] or {}
        return d
