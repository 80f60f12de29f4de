"""Shipped trained agents (agents/trained/<name>_s<seed>.zip + .json): list and load them."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ev_gym.envs.observation import N_OBS
from ev_gym.errors import ConfigError

TRAINED_DIR = Path(__file__).resolve().parent / "trained"
_STEM = re.compile(r"^(?P<name>.+)_s(?P<seed>\d+)$")


@dataclass(frozen=True, slots=True)
class TrainedAgent:
    """One saved agent: name (e.g. preheat-ppo), training seed, paths and metadata."""

    name: str
    seed: int
    zip_path: Path
    meta: dict[str, Any]

    @property
    def task(self) -> str:
        return self.meta["task"]

    @property
    def algo(self) -> str:
        return self.meta["algo"]

    def load(self):
        """The SB3 model (CPU); has `predict(obs, state, episode_start, deterministic)`."""
        from agents.config import algo_class

        model = algo_class(self.algo).load(self.zip_path, device="cpu")
        n_model = model.observation_space.shape[-1]
        return ObservationPrefix(model, n_model) if n_model < N_OBS else model


class ObservationPrefix:
    """An agent trained before the observation grew (19 entries; the cabin entries were appended after them):
    `predict` passes it the first `n_obs` entries of today's observation, which mean what they meant then.
    Retrained agents (issue 14) see the whole observation and need no adapter."""

    def __init__(self, model, n_obs: int):
        self.model, self.n_obs = model, int(n_obs)
        self.observation_space, self.action_space = model.observation_space, model.action_space

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation)[..., :self.n_obs]
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def find(directory: Path = TRAINED_DIR) -> dict[str, list[TrainedAgent]]:
    """Saved agents grouped by name, each list sorted by seed."""
    agents: dict[str, list[TrainedAgent]] = {}
    for meta_path in sorted(Path(directory).glob("*.json")):
        match = _STEM.match(meta_path.stem)
        zip_path = meta_path.with_suffix(".zip")
        if not match or not zip_path.exists():
            continue
        meta = json.loads(meta_path.read_text())
        agent = TrainedAgent(name=match["name"], seed=int(match["seed"]), zip_path=zip_path, meta=meta)
        agents.setdefault(agent.name, []).append(agent)
    return {k: sorted(v, key=lambda a: a.seed) for k, v in sorted(agents.items())}


def get(name: str, directory: Path = TRAINED_DIR) -> list[TrainedAgent]:
    """All seeds of the agent `name`; ConfigError listing what exists when there is none."""
    agents = find(directory)
    if name not in agents:
        raise ConfigError(f"no trained agent {name!r} in {directory}; available: {sorted(agents)}")
    return agents[name]
