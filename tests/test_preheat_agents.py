"""configs/agents/preheat_ppo.toml trains on the project vector env at an ambient range that covers every benchmark
temperature, and validates on temperatures of the benchmark's grid (issue 22)."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

from ev_gym.benchmark import protocol  # noqa: E402
from ev_gym_agents import config as agent_config  # noqa: E402


def test_preheat_config_trains_over_every_benchmark_temperature():
    cfg = agent_config.load("preheat_ppo")
    lo, hi = cfg.env["ambient_temp_c"]
    temps = protocol.load().temps_c
    assert lo < min(temps) and hi > max(temps), (lo, hi, temps)
    assert set(cfg.train.val_temps_c) <= set(temps) and set(cfg.train.curve_temps_c) <= set(temps)
    assert cfg.train.vec_env == "project"
