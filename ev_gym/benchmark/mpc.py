"""Model-predictive control with the validated kernel as its model and a preview of the cycle ahead.

`MPCPolicy` has an SB3-style `predict(obs)` like every benchmarked policy. It holds its own copy of the model
(the env's compiled step on the task's model config, cycle and reward weights: `stage.run_stage`) and knows the
cycle's target speeds `horizon_s` ahead; in the plugged window it also knows the departure time (the observed
`time_to_departure_s`), and plans to the departure plus `horizon_s` of driving. Every `interval_s` it
re-optimises: each held candidate row (battery-heater x cabin-heater shares, `MPCSettings`) is simulated over the
horizon from its model state, the regen share chosen per step by the same one-step oracle as the optimum, and
the row with the best predicted reward is applied until the next decision (move blocking with one block; no
terminal value: heat still stored at the horizon's end counts for nothing). The regen column is decided every
step by the oracle on the model.

State estimate: the model state is advanced with the applied action and then corrected with the measured
values in each observation (speed, SOC, RC voltage, battery and cabin temperature); the unmeasured memories
(driver PID, limiter) come from the model. `decision_ms` records the wall time of each re-optimisation,
`max_correction` the largest correction (the model's one-step prediction error, float32 rounding of the obs).
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from ev_gym.benchmark import stage as st
from ev_gym.benchmark.optimum import REGEN_ACTIONS
from ev_gym.envs import observation as env_obs
from ev_gym.model.layout import N_OUT, N_STATE, S

MEASURED = (("speed_mps", S.speed_mps), ("soc", S.soc), ("v_rc_v", S.v_rc_v), ("battery_temp_c", S.battery_temp_c),
            ("cabin_temp_c", S.cabin_temp_c))


@dataclass(frozen=True, slots=True, kw_only=True)
class MPCSettings:
    """Horizon, decision interval (s) and the candidate heater shares (fractions of the ratings)."""

    horizon_s: float = 120.0
    interval_s: float = 30.0
    battery_heater_shares: tuple[float, ...] = (0.0, 0.5, 1.0)
    cabin_heater_shares: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)

    def __post_init__(self) -> None:
        from ev_gym.errors import ConfigError

        for name in ("horizon_s", "interval_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ConfigError(f"mpc.{name} = {value!r}: must be a number > 0 (s)")


@njit(cache=True)
def best_row(r, s, o, ep, rows, n_steps: int, levels) -> int:
    """Index of the held row with the best simulated reward over the next `n_steps` from (s, o, ep)."""
    s1, o1, ep1 = np.empty_like(s), np.empty_like(o), np.empty_like(ep)
    probe, terms = np.empty_like(o), np.zeros(8)
    action = np.empty(rows.shape[1], dtype=np.float32)
    no_log = np.empty((0, rows.shape[1]), dtype=np.float32)
    best, best_total = 0, -np.inf
    for a in range(rows.shape[0]):
        st._copy(s1, s)
        st._copy(o1, o)
        st._copy(ep1, ep)
        for j in range(action.size):
            action[j] = rows[a, j]
        total, _ = st.run_stage(r, s1, o1, probe, ep1, terms, action, n_steps, levels, False, 0.0, 0.0, no_log, 0)
        if total > best_total + 1e-12:
            best, best_total = a, total
    return best


class MPCPolicy:
    """MPC for one task on one cycle and ambient (the benchmark builds one per episode; module docstring).

    Args:
        env_kwargs: the episode's gym.make keyword arguments (task, cycle, ambient_temp_c, weights, ...): the
            model the MPC predicts with.
        settings: horizon, interval and candidate shares.
    """

    def __init__(self, env_kwargs: dict, settings: MPCSettings | None = None):
        from ev_gym.envs.env import EnvOptions, Run

        self.settings = settings or MPCSettings()
        self.run = Run.build(EnvOptions.from_kwargs(env_kwargs))
        r = self.r = self.run.arrays
        self.dt_s = float(r.g[env_obs.G.dt_s])
        self.levels = np.array(REGEN_ACTIONS, dtype=np.float32)
        heaters = self.settings.battery_heater_shares if r.heater_col >= 0 else (0.0,)
        cabins = self.settings.cabin_heater_shares if r.cabin_col >= 0 else (0.0,)
        rows = []
        for h, c in itertools.product(heaters, cabins):
            row = np.ones(self.run.n_actions, dtype=np.float32)
            if r.heater_col >= 0:
                row[r.heater_col] = 2.0 * h - 1.0
            if r.cabin_col >= 0:
                row[r.cabin_col] = 2.0 * c - 1.0
            rows.append(row)
        self.rows = np.array(rows, dtype=np.float32)
        self.decision_ms: list[float] = []
        self.reset()

    def reset(self) -> None:
        self._s = None
        self._row = self.rows[0]
        self.decision_ms = []
        self.max_correction = 0.0   # largest |model - measured| of a measured state (SI units) this episode

    def _start(self, d: dict) -> None:
        r = self.r
        self._s, self._o, self._probe = np.zeros(N_STATE), np.zeros(N_OUT), np.zeros(N_OUT)
        self._ep = np.zeros(env_obs.N_EP)
        n_pre = int(round(d["time_to_departure_s"] / self.dt_s))
        env_obs.reset_episode(r.p, r.tab, self._s, self._o, self._ep, r.g, r.target_mps, 0, int(r.offsets[0]),
                              int(r.n_drive[0]), n_pre, d["ambient_temp_c"], d["soc"], d["battery_temp_c"])

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        d = env_obs.decode_observation(observation)
        if self._s is None:
            self._start(d)
        for name, index in MEASURED:
            self.max_correction = max(self.max_correction, abs(self._s[index] - d[name]))
            self._s[index] = d[name]
        ep, interval = self._ep, max(1, round(self.settings.interval_s / self.dt_s))
        k, n_pre = int(ep[env_obs.E.k]), int(ep[env_obs.E.n_pre])
        if self.rows.shape[0] > 1 and k % interval == 0:
            horizon = round(self.settings.horizon_s / self.dt_s) + max(0, n_pre - k)
            horizon = min(horizon, n_pre + int(ep[env_obs.E.n_drive]) - k)
            start = time.perf_counter()
            self._row = self.rows[best_row(self.r, self._s, self._o, self._ep, self.rows, horizon, self.levels)]
            self.decision_ms.append(1e3 * (time.perf_counter() - start))
        action = np.empty_like(self._row)
        sc_s, sc_o, sc_ep = np.empty_like(self._s), np.empty_like(self._o), np.empty_like(self._ep)
        st.oracle_step(self.r, self._s, self._o, self._probe, self._ep, np.zeros(8), action, self.levels, False,
                       0.0, 0.0, self._row, sc_s, sc_o, sc_ep)   # the step's choice; the model advanced with it
        return action, None
