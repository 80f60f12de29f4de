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
        info = {"reward_terms": {name: self._terms[:, j].copy() for j, name in enumerate(REWARD_TERMS)}}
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


def make_vec(num_envs: int, **kwargs) -> EVColdCycleVectorEnv:
    """`EVColdCycleVectorEnv(num_envs, **kwargs)`: kwargs as gym.make("EVColdCycle-v0", ...) plus `parallel`."""
    return EVColdCycleVectorEnv(num_envs, **kwargs)


def _sb3_adapter_class():
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    class SB3VecEnvAdapter(VecEnv):
        """Present an EVColdCycleVectorEnv to Stable-Baselines3 as a `VecEnv`.

        `model = PPO("MlpPolicy", SB3VecEnvAdapter(ev_gym.make_vec(64, task="preheat")))`. On an episode end the
        returned observation is the next episode's first; `infos[i]["terminal_observation"]` holds the last,
        `infos[i]["TimeLimit.truncated"]` tells truncation from termination, `infos[i]["episode_metrics"]` the
        metrics. Seeding: `seed(s)` applies at the next reset (one generator for the batch).
        """

        def __init__(self, venv: EVColdCycleVectorEnv):
            self.venv = venv
            super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
            self._actions = None

        def reset(self):
            seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
            obs, _ = self.venv.reset(seed=seed)
            self._reset_seeds()
            return obs

        def step_async(self, actions) -> None:
            self._actions = actions

        def step_wait(self):
            obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
            dones = terminated | truncated
            infos = [{} for _ in range(self.num_envs)]
            if dones.any():
                for i in np.flatnonzero(dones):
                    infos[i] = {"terminal_observation": info["final_obs"][i],
                                "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                                "episode_metrics": info["episode_metrics"][i]}
            return obs, rewards.astype(np.float32), dones, infos

        def close(self) -> None:
            self.venv.close()

        def get_attr(self, attr_name, indices=None):
            return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

        def set_attr(self, attr_name, value, indices=None) -> None:
            raise AttributeError("SB3VecEnvAdapter: sub-envs share one batched object; set_attr is not supported")

        def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
            raise AttributeError("SB3VecEnvAdapter: env_method is not supported (no per-sub-env objects)")

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False for _ in self._get_indices(indices)]

    return SB3VecEnvAdapter


def __getattr__(name: str):
    if name == "SB3VecEnvAdapter":  # built lazily so that importing the vector env does not import SB3/torch
        cls = _sb3_adapter_class()
        globals()[name] = cls
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
