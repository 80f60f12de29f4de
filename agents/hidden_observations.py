"""Observation entries an agent is not shown: `[train].hide_observations` of an agent config.

A hidden entry reaches the agent as 0 (its normalised value, constant), in training (`HiddenObservationsVecEnv`
over the SB3 vector env), in the DP demonstrations it is fitted to (agents/imitation.py) and wherever it acts
(`HiddenObservationsPolicy`: validation, learning curves, the benchmark's loader reads the names from the agent's
json). Why: `progress_frac` tells an agent how long the episode is before it departs (steps done / episode steps,
the plugged window included), so a policy fitted on the four training cycles can tell them apart by their length
and learns a per-cycle heating that does not transfer (docs/training.md, "Imitating the DP optimum"). Rules and
references (the tuned heuristic, a residual agent's base) see the whole observation.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from ev_gym.envs.observation import OBS_NAMES
from ev_gym.errors import ConfigError

HIDDEN_VALUE = 0.0   # what a hidden entry reads (normalised observation units)


def hidden_indices(names, where: str = "[train].hide_observations") -> tuple[int, ...]:
    """Observation indices of `names` (entries of ev_gym.envs.observation.OBS_NAMES); ConfigError naming `where`
    and the value for an unknown or repeated name."""
    out = []
    for name in names:
        if name not in OBS_NAMES:
            raise ConfigError(f"{where}: {name!r} is not an observation entry; allowed {list(OBS_NAMES)}")
        if OBS_NAMES.index(name) in out:
            raise ConfigError(f"{where}: {name!r} is listed twice")
        out.append(OBS_NAMES.index(name))
    return tuple(out)


def hidden_of(cfg) -> tuple[int, ...]:
    """Observation indices an agent config's agent is not shown (`[train].hide_observations`)."""
    return hidden_indices(cfg.train.hide_observations) if cfg.train.hide_observations else ()


def hide(observations, indices: tuple[int, ...]) -> np.ndarray:
    """A float32 copy of `observations` (..., observation size) with the entries `indices` at HIDDEN_VALUE."""
    out = np.array(observations, dtype=np.float32, copy=True)
    if indices:
        out[..., list(indices)] = HIDDEN_VALUE
    return out


class HiddenObservationsPolicy:
    """A policy (SB3-style `predict`, one observation or a batch) passed the observation with `indices` hidden.
    It delegates nothing else: the episode scorers' fast path (agents/fast_predict.py) must not reach past it to
    the network."""

    def __init__(self, model, indices: tuple[int, ...]):
        from .fast_predict import deterministic_actions

        self.model, self.indices = deterministic_actions(model), tuple(indices)
        self.observation_space = getattr(model, "observation_space", None)
        self.action_space = getattr(model, "action_space", None)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self.model.predict(hide(observation, self.indices), state=state, episode_start=episode_start,
                                  deterministic=deterministic)


class HiddenObservationsVecEnv(VecEnvWrapper):
    """Training view of a vector env: every observation (reset, step, and the terminal observation SB3 bootstraps
    from) with `indices` hidden."""

    def __init__(self, venv, indices: tuple[int, ...]):
        super().__init__(venv)
        self.indices = tuple(indices)

    def reset(self):
        return hide(self.venv.reset(), self.indices)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = hide(info["terminal_observation"], self.indices)
        return hide(obs, self.indices), rewards, dones, infos
