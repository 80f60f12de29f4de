"""The fixed held-out episodes a learning curve scores: the protocol's held-out cycles x ambient temperatures,
every episode reset with the benchmark's env seed (`SEED_BASE` + seed index), stepped every second like the
benchmark. Used by `python -m ev_gym_agents.curves` and, scoring only, by the training runs
(`[train].curve_temps_c`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import AgentConfig
from .fast_predict import deterministic_actions
from .validation import VectorEpisodes


@dataclass(frozen=True, slots=True)
class HeldOut:
    """The fixed held-out episodes (gym.make kwargs), reset with the env seed of benchmark seed `seed_index`."""

    episodes: tuple[dict, ...]
    seed_index: int = 0

    @property
    def env_seed(self) -> int:
        from ev_gym.benchmark.episodes import SEED_BASE

        return SEED_BASE + self.seed_index

    @classmethod
    def build(cls, cfg: AgentConfig, *, temps_c: list[float], cycles: list[str] | None) -> HeldOut:
        from ev_gym.envs.env import CYCLE_SPLITS

        kwargs = cfg.env_kwargs(held_out=True)
        split = kwargs["cycle"]
        names = cycles or (list(CYCLE_SPLITS[split]) if split in CYCLE_SPLITS else [split])
        return cls(tuple({**kwargs, "cycle": c, "ambient_temp_c": float(t)} for c in names for t in temps_c))

    @property
    def labels(self) -> list[str]:
        """'<cycle>@<ambient degC>' per episode (what a recorded curve names its episodes by)."""
        return [f"{kw['cycle']}@{kw['ambient_temp_c']:g}" for kw in self.episodes]

    def mean_reward(self, policy) -> float:
        """Mean deterministic episode reward of `policy` (SB3-style predict) over the episodes, one at a time
        through gym.make and the benchmark's run_episode."""
        from ev_gym.benchmark.episodes import make_env, run_episode

        policy = deterministic_actions(policy)
        rewards = []
        for kwargs in self.episodes:
            env = make_env(kwargs)
            rewards.append(run_episode(policy, env, seed=self.env_seed)[0]["episode_reward"])
            env.close()
        return float(np.mean(rewards))

    def vector(self) -> VectorEpisodes:
        """The same episodes in one vector env (`rewards(policy)` per episode, all at once)."""
        return VectorEpisodes(list(self.episodes), [self.env_seed] * len(self.episodes))
