"""Every retrained agent set is what its config in configs/agents trains: the config trains on the project vector
env at an ambient range that covers every benchmark temperature and validates on temperatures of the benchmark's
grid, and each shipped agent's metadata holds that config up to the seed (issue 22)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from ev_gym.benchmark import protocol  # noqa: E402
from ev_gym.envs.env import CYCLE_SPLITS  # noqa: E402
from ev_gym_agents import config as agent_config  # noqa: E402
from ev_gym_agents.trained import find  # noqa: E402
from ev_gym_agents.validation import validation_episodes  # noqa: E402

SHIPPED_CONFIGS = {"regen_blend-ppo": "regen_blend_ppo", "preheat-ppo": "preheat_ppo", "cabin-ppo": "cabin_ppo",
                   "all-ppo": "all_ppo", "regen_blend-dp-bc": "regen_blend_dp_bc", "preheat-dp-bc": "preheat_dp_bc",
                   "cabin-dp-bc": "cabin_dp_bc", "all-dp-bc": "all_dp_bc"}
# [train] keys newer than some shipped agents
LATER_TRAIN_KEYS = ("parallel_env", "residual_on", "residual_scale", "residual_penalty", "critic_warmup",
                    "hide_observations")
FOUND = find()
SHIPPED = [agent for name in SHIPPED_CONFIGS for agent in FOUND.get(name, [])]


@pytest.mark.parametrize("config_name", sorted(SHIPPED_CONFIGS.values()))
def test_the_config_trains_over_every_benchmark_temperature(config_name):
    cfg = agent_config.load(config_name)
    lo, hi = cfg.env["ambient_temp_c"]
    temps = protocol.load().temps_c
    assert lo < min(temps) and hi > max(temps), (lo, hi, temps)
    assert set(cfg.train.val_temps_c) <= set(temps) and set(cfg.train.curve_temps_c) <= set(temps)
    assert cfg.train.vec_env == "project" and cfg.train.val_freq > 0


@pytest.mark.parametrize("name", sorted(SHIPPED_CONFIGS))
def test_five_seeds_are_shipped(name):
    assert sorted(a.seed for a in FOUND.get(name, [])) == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("agent", SHIPPED, ids=lambda a: f"{a.name}_s{a.seed}")
def test_the_shipped_agent_is_what_the_config_trains(agent):
    cfg = agent_config.load(SHIPPED_CONFIGS[agent.name])
    expected = json.loads(json.dumps(replace(cfg, train=replace(cfg.train, seed=agent.seed)).to_dict()))
    # [train] keys added after an agent was trained are absent from its metadata; at their defaults they
    # leave the training unchanged (parallel_env: the serial env's numbers, tests/test_train_vector.py)
    defaults = agent_config.TrainParams()
    for key in sorted(set(expected["train"]) - set(agent.meta["config"]["train"])):
        default = getattr(defaults, key)
        default = list(default) if isinstance(default, tuple) else default   # as the json stores it
        assert key in LATER_TRAIN_KEYS and expected["train"][key] == default, key
        del expected["train"][key]
    assert agent.meta["config"] == expected   # tuples as the json stores them: lists
    assert agent.meta["vec_env"] == "project"
    assert agent.meta["env_steps"] == agent.meta["timesteps"] * cfg.train.action_repeat
    assert agent.meta["validation_selection"]["n_episodes"] == len(validation_episodes(cfg))   # selected on them
    if cfg.imitation is not None:   # no RL: the fit to the seed's own DP demonstrations, of training cycles only
        record = agent.meta["imitation"]
        assert agent.meta["timesteps"] == 0 and record["n_episodes"] == cfg.imitation.episodes
        assert {e["cycle"] for e in record["episodes"]} == set(CYCLE_SPLITS["train"])
        assert [e["env_seed"] for e in record["episodes"]][:1] == [30_000 + 1000 * agent.seed]


WARM_C = 25.0   # the benchmark's warm temperature: the heaters should stay off


def _warm_validation_rewards(config_name: str, agent_name: str) -> tuple[list[float], float]:
    """(each shipped seed's mean reward, the tuned heuristic's) on the config's validation episodes at WARM_C."""
    from ev_gym.benchmark.policy_catalog import HEURISTIC, builtin_policy
    from ev_gym_agents.validation import per_episode_rewards

    cfg = agent_config.load(config_name)
    warm = replace(cfg, train=replace(cfg.train, val_temps_c=(WARM_C,)))
    heuristic = per_episode_rewards(builtin_policy(HEURISTIC, cfg.task), warm).mean()
    return [per_episode_rewards(agent.load(), warm).mean() for agent in FOUND[agent_name]], heuristic


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="floor (docs/training.md, 'The all retrain' and 'A bounded mean against the "
                   "heat-for-nothing floor'): at 25 degC every all-ppo seed heats from the grid early in the "
                   "plugged window; the critic credits battery heat at every ambient, and neither a bounded-mean "
                   "policy nor a 256 x 256 critic removed it")
def test_the_all_agents_are_not_worse_than_the_heuristic_when_warm():
    """The warm target on the validation episodes at 25 degC (the training cycles): the seed-mean reward of
    all-ppo is within 0.2 of the tuned heuristic's (which is the stock controls there)."""
    agents, heuristic = _warm_validation_rewards("all_ppo", "all-ppo")
    assert np.mean(agents) >= heuristic - 0.2, (agents, heuristic)


def test_the_imitation_agents_are_not_worse_than_the_heuristic_when_warm():
    """The warm target on the validation episodes at 25 degC (the training cycles), as above, for all-dp-bc: the
    clipped mean reproduces the DP's heaters off (bound_target), so nothing heats for nothing."""
    agents, heuristic = _warm_validation_rewards("all_dp_bc", "all-dp-bc")
    assert np.mean(agents) >= heuristic - 0.2, (agents, heuristic)


def test_the_preheat_imitation_agents_reach_the_heuristic_before_us06_at_0_degc():
    """The cold-cell target on the held-out cell that decided the first preheat-dp-bc set's miss (us06, 0 degC),
    scored as the quick grid scores it: benchmark seed i runs agent seed i on env seed SEED_BASE + i (i < 3), and
    the seed-mean reward is within 0.2 of the tuned heuristic's. The first set saw progress_frac and heated before
    us06 what the DP heats before hwfet, the training cycle of about its length (nothing: 1.0 below the
    heuristic); the shipped set does not see it (`[train].hide_observations`)."""
    from ev_gym.benchmark.episodes import SEED_BASE, make_env, run_episode
    from ev_gym.benchmark.policy_catalog import HEURISTIC, builtin_policy
    from ev_gym.benchmark.protocol import QUICK_GRID

    kwargs = {**protocol.load().held_out_env_kwargs("preheat"), "cycle": "us06", "ambient_temp_c": 0.0}

    def reward(policy, seed: int) -> float:
        return run_episode(policy, make_env(kwargs), seed=SEED_BASE + seed)[0]["episode_reward"]

    seeds = range(QUICK_GRID[1])
    heuristic = [reward(builtin_policy(HEURISTIC, "preheat"), i) for i in seeds]
    agents = [reward(FOUND["preheat-dp-bc"][i].load(), i) for i in seeds]
    assert np.mean(agents) >= np.mean(heuristic) - 0.2, (agents, heuristic)
