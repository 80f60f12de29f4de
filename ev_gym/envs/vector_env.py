"""Batched EVColdCycle-v0: all sub-envs advance in one compiled call of `ev_gym.model.kernel.step` loops.

`EVColdCycleVectorEnv` is a `gymnasium.vector.VectorEnv` (autoreset mode SAME_STEP: when a sub-env's
episode ends, the returned observation is already the first of its next episode; the last one is in
`info["final_obs"]`, the episode's metrics in `info["episode_metrics"]`, masks `info["_final_obs"]`,
`info["_episode_metrics"]`). Per-sub-env state lives in 2-D arrays (one row per sub-env) and the same
compiled functions as the single env (`ev_gym.envs.observation`) do the step, the observation, the reward and
the reset, so a sub-env follows exactly the trajectory of `EVColdCycleEnv` given the same start.

Randomness: every step draws the start conditions a sub-env would use if it resets (three uniforms per
sub-env) from `self.np_random`; same seed -> same trajectories.

SB3: `SB3VecEnvAdapter(vec_env)` is a `stable_baselines3.common.vec_env.VecEnv` with SB3's conventions
(`dones`, a list of info dicts with `terminal_observation` and `TimeLimit.truncated`).
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba import njit, prange

from ev_gym.envs import observation as env_obs
from ev_gym.envs.env import EnvOptions, Run
from ev_gym.envs.observation import EP, N_EP, N_OBS, REWARD_TERMS
from ev_gym.errors import ConfigError
from ev_gym.model.layout import N_OUT, N_STATE

_N_TERMS = len(REWARD_TERMS)


@njit(cache=True)
def _step_one(i, p, tab, S, O, E, g, target, grade, offsets, n_drive, plat_t, plat_c, preview, actions, regen_col,
              heater_col, heater_max_w, u, amb_lo, amb_hi, soc_lo, soc_hi, tb_fixed, n_pre, obs, rewards, terminated,
              truncated, terms, final_obs, final_e, final_s) -> None:
    """Sub-env i: step (same compiled functions as the single env), and on episode end keep its last
    observation/episode/state rows and reset it in place."""
    regen, heater = env_obs.action_to_controls(actions[i], regen_col, heater_col, heater_max_w)
    r, te, tr = env_obs.advance(p, tab, S[i], O[i], E[i], g, target, grade, plat_t, plat_c, regen, heater, terms[i])
    rewards[i], terminated[i], truncated[i] = r, te, tr
    if te or tr:
        env_obs.encode(p, tab, S[i], O[i], E[i], g, target, grade, plat_t, plat_c, preview, final_obs[i])
        final_e[i, :] = E[i]
        final_s[i, :] = S[i]
        c, amb, soc0 = env_obs.sample_episode(u[i, 0], u[i, 1], u[i, 2], offsets.size, amb_lo, amb_hi, soc_lo,
                                              soc_hi)
        tb0 = amb if np.isnan(tb_fixed) else tb_fixed
        env_obs.reset_episode(p, tab, S[i], O[i], E[i], g, target, c, offsets[c], n_drive[c], n_pre, amb, soc0, tb0)
    env_obs.encode(p, tab, S[i], O[i], E[i], g, target, grade, plat_t, plat_c, preview, obs[i])


@njit(cache=True)
def _loop_serial(p, tab, S, O, E, g, target, grade, offsets, n_drive, plat_t, plat_c, preview, actions, regen_col,
                 heater_col, heater_max_w, u, amb_lo, amb_hi, soc_lo, soc_hi, tb_fixed, n_pre, obs, rewards,
                 terminated, truncated, terms, final_obs, final_e, final_s) -> None:
    for i in range(S.shape[0]):
        _step_one(i, p, tab, S, O, E, g, target, grade, offsets, n_drive, plat_t, plat_c, preview, actions,
                  regen_col, heater_col, heater_max_w, u, amb_lo, amb_hi, soc_lo, soc_hi, tb_fixed, n_pre, obs,
                  rewards, terminated, truncated, terms, final_obs, final_e, final_s)


@njit(cache=True, parallel=True)
def _loop_parallel(p, tab, S, O, E, g, target, grade, offsets, n_drive, plat_t, plat_c, preview, actions, regen_col,
                   heater_col, heater_max_w, u, amb_lo, amb_hi, soc_lo, soc_hi, tb_fixed, n_pre, obs, rewards,
                   terminated, truncated, terms, final_obs, final_e, final_s) -> None:
    for i in prange(S.shape[0]):
        _step_one(i, p, tab, S, O, E, g, target, grade, offsets, n_drive, plat_t, plat_c, preview, actions,
                  regen_col, heater_col, heater_max_w, u, amb_lo, amb_hi, soc_lo, soc_hi, tb_fixed, n_pre, obs,
                  rewards, terminated, truncated, terms, final_obs, final_e, final_s)


class EVColdCycleVectorEnv(VectorEnv):
    """`num_envs` copies of EVColdCycle-v0 stepped together (see module docstring).

    Arguments: `num_envs`, `parallel` (False, default: one thread; True: numba `prange` over sub-envs,
    which only pays off on an otherwise idle multi-core machine, see docs/env.md), and the
    keyword arguments of EVColdCycle-v0 (same validation). Actions: (num_envs, n) in [-1, 1] (clipped);
    wrong shape or NaN raises ValueError. Observations: (num_envs, 19) float32.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int, *, parallel: bool = False, **kwargs):
        if not (isinstance(num_envs, int | np.integer) and num_envs >= 1):
            raise ConfigError(f"num_envs = {num_envs!r}: must be an int >= 1")
        if not isinstance(parallel, bool):
            raise ConfigError(f"parallel = {parallel!r}: allowed values (False, True)")
        self.num_envs = int(num_envs)
        self.options = EnvOptions.from_kwargs(kwargs)
        self.run = Run.build(self.options)
        self.render_mode = None
        self.single_observation_space = self.run.observation_space()
        self.single_action_space = self.run.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._loop = _loop_parallel if parallel else _loop_serial
        n, r = self.num_envs, self.options._resolved
        (self._amb_lo, self._amb_hi), (self._soc_lo, self._soc_hi) = r["ambient"], r["soc"]
        tb = self.options.initial_battery_temp_c
        self._tb_fixed = float("nan") if tb is None else float(tb)
        self._S, self._O, self._E = np.zeros((n, N_STATE)), np.zeros((n, N_OUT)), np.zeros((n, N_EP))
        self._final_S, self._final_E = np.zeros((n, N_STATE)), np.zeros((n, N_EP))
        self._obs = np.zeros((n, N_OBS), dtype=np.float32)
        self._final_obs = np.zeros((n, N_OBS), dtype=np.float32)
        self._rewards = np.zeros(n)
        self._terminated = np.zeros(n, dtype=np.bool_)
        self._truncated = np.zeros(n, dtype=np.bool_)
        self._terms = np.zeros((n, _N_TERMS))
        self._needs_reset = True

    @property
    def bytes_per_env(self) -> int:
        """Memory of the per-sub-env arrays (state, outputs, episode, observations, terms, finals), bytes."""
        arrays = (self._S, self._O, self._E, self._final_S, self._final_E, self._obs, self._final_obs,
                  self._rewards, self._terminated, self._truncated, self._terms)
        return sum(a.nbytes for a in arrays) // self.num_envs + 3 * 8  # + the per-step uniforms

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if isinstance(seed, list):
            raise ConfigError("EVColdCycleVectorEnv.reset: seed must be an int or None (one generator for the batch)")
        super().reset(seed=seed)
        if options:
            raise ConfigError(f"reset(options={options!r}): EVColdCycleVectorEnv takes no reset options")
        run, u = self.run, self.np_random.random((self.num_envs, 3))
        for i in range(self.num_envs):
            c, amb, soc0 = env_obs.sample_episode(u[i, 0], u[i, 1], u[i, 2], len(run.cycle_names), self._amb_lo,
                                                  self._amb_hi, self._soc_lo, self._soc_hi)
            tb0 = amb if np.isnan(self._tb_fixed) else self._tb_fixed
            env_obs.reset_episode(run.p, run.tab, self._S[i], self._O[i], self._E[i], run.g, run.target_mps, c,
                                  int(run.offsets[c]), int(run.n_drive[c]), run.n_pre, amb, soc0, tb0)
            env_obs.encode(run.p, run.tab, self._S[i], self._O[i], self._E[i], run.g, run.target_mps, run.grade_rad,
                           run.plating_temp_c, run.plating_c_rate, run.preview_steps, self._obs[i])
        self._needs_reset = False
        return self._obs.copy(), {}

    def step(self, actions):
        if self._needs_reset:
            raise RuntimeError("EVColdCycleVectorEnv: call reset() before step()")
        a = np.asarray(actions, dtype=np.float32)
        expected = (self.num_envs, self.run.n_actions)
        if a.shape != expected:
            raise ValueError(f"EVColdCycleVectorEnv (task {self.options.task!r}): actions must have shape {expected}, "
                             f"got {a.shape}")
        if not np.isfinite(a).all():
            bad = tuple(int(j) for j in np.argwhere(~np.isfinite(a))[0])
            raise ValueError(f"EVColdCycleVectorEnv: actions contain NaN or inf (first at {bad})")
        run = self.run
        u = self.np_random.random((self.num_envs, 3))
        self._loop(run.p, run.tab, self._S, self._O, self._E, run.g, run.target_mps, run.grade_rad,
                          run.offsets, run.n_drive, run.plating_temp_c, run.plating_c_rate, run.preview_steps, a,
                          run.regen_col, run.heater_col, run.heater_max_w, u, self._amb_lo, self._amb_hi,
                          self._soc_lo, self._soc_hi, self._tb_fixed, run.n_pre, self._obs, self._rewards,
                          self._terminated, self._truncated, self._terms, self._final_obs, self._final_E,
                          self._final_S)
        info = {"reward_terms": {name: self._terms[:, j].copy() for j, name in enumerate(REWARD_TERMS)}} \
            if self.options.step_info else {}
        mask = self._terminated | self._truncated
        if mask.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            metrics = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(mask):
                final_obs[i] = self._final_obs[i].copy()
                metrics[i] = run.episode_metrics(self._final_E[i], self._final_S[i], bool(self._terminated[i]))
            info.update(final_obs=final_obs, _final_obs=mask, episode_metrics=metrics, _episode_metrics=mask)
        return self._obs.copy(), self._rewards.copy(), self._terminated.copy(), self._truncated.copy(), info

    def episode_steps(self) -> np.ndarray:
        """Steps taken in each sub-env's current episode."""
        return self._E[:, EP["k"]].astype(np.int64)

    # Gymnasium VectorEnv calls that clients make (skrl, wrappers). There are no per-sub-env objects: an
    # attribute or method is one of the batch, so `call`/`get_attr` evaluate it once and return that value for
    # every sub-env, and `set_attr` needs one value for all of them.
    def render(self) -> None:
        """None: EVColdCycle-v0 has no rendering (render_mode None, Gymnasium's convention)."""
        return None

    def call(self, name: str, *args, **kwargs) -> tuple:
        """`getattr(self, name)(*args, **kwargs)` (or the attribute itself if not callable), evaluated once,
        as a tuple of num_envs references to that one result (SyncVectorEnv's return shape)."""
        value = getattr(self, name)
        result = value(*args, **kwargs) if callable(value) else value
        return tuple(result for _ in range(self.num_envs))

    def get_attr(self, name: str) -> tuple:
        """The attribute `name` of the batch, once per sub-env (see `call`)."""
        return self.call(name)

    def set_attr(self, name: str, values) -> None:
        """Set the attribute `name`: one value, or a list/tuple of num_envs equal values (Gymnasium's form).

        Raises:
            ValueError: wrong number of values, or different values for different sub-envs (they share one
                batch object).
        """
        if isinstance(values, list | tuple):
            if len(values) != self.num_envs:
                raise ValueError(f"EVColdCycleVectorEnv.set_attr({name!r}): {len(values)} values for "
                                 f"{self.num_envs} sub-envs")
            if any(not _same_value(v, values[0]) for v in values[1:]):
                raise ValueError(f"EVColdCycleVectorEnv.set_attr({name!r}): sub-envs share one batch object, "
                                 f"so every sub-env needs the same value; got {list(values)!r}")
            values = values[0]
        setattr(self, name, values)


def _same_value(a, b) -> bool:
    """a == b, elementwise for arrays; False where the values cannot be compared."""
    if a is b:
        return True
    try:
        return bool(np.all(np.asarray(a == b)))
    except (TypeError, ValueError):
        return False


def make_vec(num_envs: int, *, render_mode: str | None = None, **kwargs) -> EVColdCycleVectorEnv:
    """`EVColdCycleVectorEnv(num_envs, **kwargs)`: kwargs as gym.make("EVColdCycle-v0", ...) plus `parallel`.
    Also the `vector_entry_point` of EVColdCycle-v0 (`gym.make_vec(..., vectorization_mode="vector_entry_point")`);
    `render_mode` must be None (no rendering)."""
    if render_mode is not None:
        from ev_gym.errors import UnsupportedRenderModeError

        raise UnsupportedRenderModeError(f"render_mode = {render_mode!r}: EVColdCycle-v0 has no rendering; "
                                         "allowed None")
    return EVColdCycleVectorEnv(num_envs, **kwargs)

