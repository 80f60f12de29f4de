"""Uncertainties that hold: a fit's block-sandwich covariance plus the measured trip-to-trip floor.

Within one trip the residual's systematic parts (wind, tyre pressure, driver, the accelerometer grade's bias)
are nearly constant, so no resampling inside the trip sees them: on the shipped trips without a declared
load, forced single-trip fits of extra_mass scatter by ~50 kg while their own standard errors say ~15 kg.
The TRIP FLOOR is that scatter, measured: the covariance of forced fits of an effect set on trips of the
validated car that carry nothing undeclared (`studies.coverage_study --floors` writes it to
ev_gym/data/calibration/trip_floors.json with its trips and base). A fit on n trips then has

    cov_total = cov_block + cov_floor / n

(trip deviations independent between trips), and its interval uses Student's t with n_floor - 1 degrees of
freedom (the floor is estimated from n_floor trips). Effects without a measured floor keep the block
covariance alone and say so (`floor_measured` false).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np
from scipy import stats

LEVEL = 0.95


def floor_key(names, phases: bool = False) -> str:
    """The floors file's key of an effect set: names joined by '+' in the given order; '|phases' for fits
    on the phase-split residual (residuals.parts)."""
    return "+".join(names) + ("|phases" if phases else "")


@cache
def load_floors() -> dict:
    """The shipped trip floors ({} if the file is absent)."""
    path = resources.files("ev_gym") / "data" / "calibration" / "trip_floors.json"
    return json.loads(path.read_text()) if path.is_file() else {}


@dataclass(frozen=True, slots=True, kw_only=True)
class Interval:
    """Joint estimate of an effect set's magnitudes with its total covariance (physical units)."""

    names: tuple[str, ...]
    value: np.ndarray
    cov_block: np.ndarray
    cov_total: np.ndarray
    floor_measured: bool
    dof: float                       # of the t quantile (inf without a floor)
    level: float = LEVEL

    @property
    def stderr(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.cov_total), 0.0, None))

    @property
    def half_width(self) -> np.ndarray:
        return stats.t.ppf(0.5 + self.level / 2, self.dof) * self.stderr

    @property
    def corr(self) -> np.ndarray:
        se = self.stderr
        d = np.outer(se, se)
        return np.divide(self.cov_total, d, out=np.zeros_like(d), where=d > 0)

    def contains(self, truth) -> bool:
        """Whether every magnitude's interval holds `truth` (one value per name)."""
        return bool(np.all(np.abs(np.asarray(truth, float) - self.value) <= self.half_width))

    def joint_contains(self, truth) -> bool:
        """Whether the joint region (Hotelling: k F(k, dof) scaled ellipse, chi2 for inf dof) holds `truth`."""
        d = np.asarray(truth, float) - self.value
        k = d.size
        m2 = float(d @ np.linalg.pinv(self.cov_total) @ d)
        crit = stats.chi2.ppf(self.level, k) if not np.isfinite(self.dof) else k * stats.f.ppf(self.level, k, self.dof)
        return bool(m2 <= crit)


# A joint estimate whose magnitudes correlate at least this much (total covariance) is ambiguous: the trips
# say "a, or b, or both" (the trade-off bar of pipeline.TRADEOFF_CORR).
AMBIGUOUS_CORR = 0.7


def verdict(iv: Interval) -> str:
    """'ambiguous' (some pair |corr| >= AMBIGUOUS_CORR: report the joint region), 'recovered' (every
    magnitude's interval excludes its null) or 'not resolved' (some interval holds its null)."""
    from ev_gym.measured import effects as fx

    k = len(iv.names)
    if k > 1 and np.max(np.abs(iv.corr - np.eye(k))) >= AMBIGUOUS_CORR:
        return "ambiguous"
    nulls = np.array([fx.get(n).magnitude.null for n in iv.names])
    return "recovered" if np.all(np.abs(iv.value - nulls) > iv.half_width) else "not resolved"


def magnitude_interval(f, floors: dict | None = None) -> Interval:
    """The total interval of the magnitudes of fit `f` (`selection.Fit`): its block covariance plus the
    floor of its effect set divided by the number of its trips."""
    from ev_gym.measured import effects as fx

    floors = load_floors().get("floors", {}) if floors is None else floors
    idx = [f.free.index((n, fx.get(n).magnitude.name)) for n in f.names]
    value = np.array([f.values[n][fx.get(n).magnitude.name] for n in f.names])
    cov_b = f.cov_block[np.ix_(idx, idx)]
    cov_f, n_floor, complete = floor_covariance(f.names, floors, f.phases)
    if cov_f is None:
        return Interval(names=tuple(f.names), value=value, cov_block=cov_b, cov_total=cov_b, floor_measured=False,
                        dof=float("inf"))
    return Interval(names=tuple(f.names), value=value, cov_block=cov_b, cov_total=cov_b + cov_f / f.n_trips,
                    floor_measured=complete, dof=float(n_floor - 1))


def floor_covariance(names, floors: dict, phases: bool = False) -> tuple[np.ndarray | None, int, bool]:
    """(floor covariance of effect set `names`, trips it rests on, whether every member has one): the set's
    own when measured, else the diagonal of its members' single-effect floors (their correlation unmeasured;
    a member without a floor contributes 0); (None, 0, False) if no member has one."""
    own = floors.get(floor_key(names, phases))
    if own is not None:
        return np.atleast_2d(np.asarray(own["cov"], float)), int(own["n_trips"]), True
    singles = [floors.get(floor_key([n], phases)) for n in names]
    if not any(singles):
        return None, 0, False
    cov = np.diag([float(np.asarray(s["cov"]).ravel()[0]) if s else 0.0 for s in singles])
    return cov, min(int(s["n_trips"]) for s in singles if s), all(singles)
