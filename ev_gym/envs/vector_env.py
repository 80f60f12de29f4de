"""Batched EVColdCycle-v0: all sub-envs advance in one compiled call of `ev_gym.model.kernel.step` loops.

`EVColdCycleVectorEnv` is a `gymnasium.vector.VectorEnv` (autoreset mode SAME_STEP: when a sub-env's
episode ends, the returned observation is already the first of its next episode; the last one is in
`info["final_obs"]`, the episode's metrics in `info["episode_metrics"]`, masks `info["_final_obs"]`,
`info["_episode_metrics"]`). Per-sub-env state lives in 2-D arrays (one row per sub-env) and the same
compiled functions as the single env (`ev_gym.envs.observation`) do the step, the observation, the reward and
the reset, so a sub-env follows exactly the trajectory of `EVColdCycleEnv` given the same start.

Randomness: every step draws the start conditions a sub-env would use if it resets (three uniforms per
sub-env, a fourth when the plugged window is a range) from `self.np_random`; same seed -> same trajectories.

SB3: `SB3VecEnvAdapter(vec_env)` is a `stable_baselines3.common.vec_env.VecEnv` with SB3's conventions
(`dones`, a list of info dicts with `terminal_observation` and `TimeLimit.truncated`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba import njit, prange

from ev_gym.envs import observation as env_obs
from ev_gym.envs.env import EnvOptions, Run
from ev_gym.envs.observation import EP, N_EP, N_OBS, N_TERMS, REWARD_TERMS, RunArrays
from ev_gym.errors import ConfigError
from ev_gym.model.jit import NO_ALLOC
from ev_gym.model.layout import N_OUT, N_STATE


class BatchArrays(NamedTuple):
    """Per-sub-env arrays, one row per sub-env (written by the batched step)."""

    s: np.ndarray                 # kernel state (N_STATE)
    o: np.ndarray                 # last step record (N_OUT)
    probe_o: np.ndarray           # scratch step record of the observation's probe (N_OUT)
    ep: np.ndarray                # episode vector (N_EP)
    obs: np.ndarray               # float32 observations (N_OBS)
    rewards: np.ndarray
    terminated: np.ndarray        # bool
    truncated: np.ndarray         # bool
    terms: np.ndarray             # unweighted reward terms (N_TERMS)
    final_obs: np.ndarray         # last observation, episode vector and state of an episode that just ended
    final_ep: np.ndarray
    final_s: np.ndarray

    @classmethod
    def zeros(cls, n: int) -> BatchArrays:
        f = np.zeros
        return cls(s=f((n, N_STATE)), o=f((n, N_OUT)), probe_o=f((n, N_OUT)), ep=f((n, N_EP)),
                   obs=f((n, N_OBS), dtype=np.float32), rewards=f(n), terminated=f(n, dtype=np.bool_),
                   truncated=f(n, dtype=np.bool_), terms=f((n, N_TERMS)), final_obs=f((n, N_OBS), dtype=np.float32),
                   final_ep=f((n, N_EP)), final_s=f((n, N_STATE)))


@njit(cache=True, inline="always")
def _encode(r, b, i: int, obs) -> None:
    env_obs.encode(r.p, r.tab, b.s[i], b.o[i], b.probe_o[i], b.ep[i], r.g, r.target_mps, r.grade_rad,
                   r.plating_temp_c, r.plating_c_rate, r.preview_steps, obs)


@njit(cache=True, inline="always")
def _reset_one(r, b, i: int, u) -> None:
    """Sub-env i: draw a start from its row of uniforms (3, or 4 with a plugged-window range) and reset it in
    place (the single env's reset)."""
    c, amb, soc0 = env_obs.sample_episode(u[i, 0], u[i, 1], u[i, 2], r.offsets.size, r.ambient_lo_c, r.ambient_hi_c,
                                          r.soc_lo, r.soc_hi)
    n_pre = env_obs.sample_n_pre(u[i, 3], r.n_pre, r.n_pre_hi) if u.shape[1] > 3 else r.n_pre
    tb0 = amb if np.isnan(r.battery_temp_fixed_c) else r.battery_temp_fixed_c
    env_obs.reset_episode(r.p, r.tab, b.s[i], b.o[i], b.ep[i], r.g, r.target_mps, c, r.offsets[c], r.n_drive[c],
                          n_pre, amb, soc0, tb0)


@njit(cache=True, inline="always")
def _step_one(r, b, i: int, actions, u) -> None:
    """Sub-env i: step (same compiled functions as the single env), and on episode end keep its last
    observation/episode/state rows and reset it in place."""
    regen, heater, cabin = env_obs.action_to_controls(actions[i], r.regen_col, r.heater_col, r.heater_max_w,
                                                      r.cabin_col, r.cabin_heater_max_w)
    rew, te, tr = env_obs.advance(r.p, r.tab, b.s[i], b.o[i], b.ep[i], r.g, r.target_mps, r.grade_rad,
                                  r.plating_temp_c, r.plating_c_rate, regen, heater, b.terms[i], cabin)
    b.rewards[i], b.terminated[i], b.truncated[i] = rew, te, tr
    if te or tr:
        _encode(r, b, i, b.final_obs[i])
        for j in range(b.ep.shape[1]):
            b.final_ep[i, j] = b.ep[i, j]
        for j in range(b.s.shape[1]):
            b.final_s[i, j] = b.s[i, j]
        _reset_one(r, b, i, u)
    _encode(r, b, i, b.obs[i])


@njit(**NO_ALLOC)
def _loop_serial(r, b, actions, u) -> None:
    for i in range(b.s.shape[0]):
        _step_one(r, b, i, actions, u)


@njit(**NO_ALLOC)
def _step_one_called(r, b, i: int, actions, u) -> None:
    """`_step_one` as a called function for the parallel loop: inlined into the prange loop, the sub-envs'
    rewards came out 0 (tests/test_vector_env.py::test_sub_envs_follow_the_single_env_exactly[True])."""
    _step_one(r, b, i, actions, u)


@njit(cache=True, parallel=True)
def _loop_parallel(r, b, actions, u) -> None:
    for i in prange(b.s.shape[0]):
        _step_one_called(r, b, i, actions, u)


@njit(**NO_ALLOC)
def _reset_all(r, b, u) -> None:
    for i in range(b.s.shape[0]):
        _reset_one(r, b, i, u)
        _encode(r, b, i, b.obs[i])


class EVColdCycleVectorEnv(VectorEnv):
    """`num_envs` copies of EVColdCycle-v0 stepped together (see module docstring).

    Args:
        num_envs: number of sub-envs (int >= 1).
        parallel: False (default): one thread; True: numba `prange` over sub-envs, which only pays off on an
            otherwise idle multi-core machine (see docs/env.md).
        **kwargs: the keyword arguments of EVColdCycle-v0 (same validation).

    Actions: (num_envs, n) in [-1, 1] (clipped); wrong shape or NaN raises ValueError. Observations:
    (num_envs, N_OBS) float32 (`ev_gym.envs.observation.N_OBS`).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int, *, parallel: bool = False, **kwargs):
        if not (isinstance(num_envs, int | np.integer) and num_envs >= 1):
            raise ConfigError(f"num_envs = {num_envs!r}: must be an int >= 1")
        if not isinstance(parallel, bool):
            raise ConfigError(f"parallel = {parallel!r}: allowed values (False, True)")
        self.num_envs = int(num_envs)
        self.options = EnvOptions.from_kwargs(kwargs)
        self.run = run = Run.build(self.options)
        self.render_mode = None
        self.single_observation_space = run.observation_space()
        self.single_action_space = run.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._loop = _loop_parallel if parallel else _loop_serial
        self._r: RunArrays = run.arrays
        self._b = BatchArrays.zeros(self.num_envs)
        self._needs_reset = True

    @property
    def bytes_per_env(self) -> int:
        """Memory of the per-sub-env arrays (state, records, episode, observations, terms, finals), bytes."""
        return sum(a.nbytes for a in self._b) // self.num_envs + self.run.n_draws * 8  # + the per-step uniforms

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if isinstance(seed, list):
            raise ConfigError("EVColdCycleVectorEnv.reset: seed must be an int or None (one generator for the batch)")
        super().reset(seed=seed)
        if options:
            raise ConfigError(f"reset(options={options!r}): EVColdCycleVectorEnv takes no reset options")
        _reset_all(self._r, self._b, self.np_random.random((self.num_envs, self.run.n_draws)))
        self._needs_reset = False
        return self._b.obs.copy(), {}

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
        b = self._b
        self._loop(self._r, b, a, self.np_random.random((self.num_envs, self.run.n_draws)))
        info = {"reward_terms": {name: b.terms[:, j].copy() for j, name in enumerate(REWARD_TERMS)}}
        mask = b.terminated | b.truncated
        if mask.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            metrics = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(mask):
                final_obs[i] = b.final_obs[i].copy()
                metrics[i] = self.run.episode_metrics(b.final_ep[i], b.final_s[i], bool(b.terminated[i]))
            info.update(final_obs=final_obs, _final_obs=mask, episode_metrics=metrics, _episode_metrics=mask)
        return b.obs.copy(), b.rewards.copy(), b.terminated.copy(), b.truncated.copy(), info

    def episode_steps(self) -> np.ndarray:
        """Steps taken in each sub-env's current episode."""
        return self._b.ep[:, EP["k"]].astype(np.int64)


def make_vec(num_envs: int, **kwargs) -> EVColdCycleVectorEnv:
    """A batched EVColdCycle-v0.

    Args:
        num_envs: number of sub-envs (int >= 1).
        **kwargs: as `gym.make("EVColdCycle-v0", ...)`, plus `parallel` (bool, default False).

    Returns:
        An `EVColdCycleVectorEnv`.
    """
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
