"""Training through the project vector env (action repeat in its compiled step) for every PPO task config: a few
thousand decisions with real SB3 on the real env; the saved agent reloads, acts deterministically and scores
its recorded held-out reward again."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from ev_gym.benchmark.episodes import make_env, run_episode  # noqa: E402
from ev_gym_agents import config as agent_config  # noqa: E402
from ev_gym_agents.train import train  # noqa: E402

SHORT = {"cycle": "us06", "ambient_temp_c": -10.0}   # the shortest held-out cycle, one temperature


def small(task: str) -> agent_config.AgentConfig:
    """The shipped PPO config of `task` with 16 envs and a budget of a few rollouts; schedule otherwise as shipped."""
    cfg = agent_config.load(f"{task}_ppo")
    n_steps = int(cfg.algo_kwargs["n_steps"])
    train_params = replace(cfg.train, n_envs=16, total_timesteps=max(2048, 3 * 16 * n_steps), val_freq=0,
                           eval_freq=0, checkpoint_freq=0, n_eval_episodes=1)
    algo = {**cfg.algo_kwargs, "batch_size": min(int(cfg.algo_kwargs["batch_size"]), 16 * n_steps)}
    return replace(cfg, train=train_params, eval_env={**cfg.eval_env, **SHORT}, algo_kwargs=algo)


@pytest.mark.parametrize("task", ["regen_blend", "preheat", "cabin", "all", "both"])
def test_training_through_the_vector_env_saves_an_agent_that_reloads_and_acts_deterministically(tmp_path, task):
    cfg = small(task)
    assert cfg.train.vec_env == "project"
    model, meta = train(cfg, out_dir=tmp_path, progress_bar=False)
    assert meta["vec_env"] == "project" and meta["timesteps"] >= cfg.train.total_timesteps
    assert meta["env_steps"] == meta["timesteps"] * cfg.train.action_repeat
    loaded = agent_config.algo_class("ppo").load(tmp_path / f"{cfg.name}_s0.zip", device="cpu")
    rng = np.random.default_rng(0)
    space = loaded.observation_space
    obs = rng.uniform(space.low, space.high, (32, *space.shape)).astype(np.float32)
    a1, a2 = loaded.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(a1, model.predict(obs, deterministic=True)[0])
    assert np.unique(a1, axis=0).shape[0] > 1          # a state-feedback law, not a constant
    metrics, _ = run_episode(loaded, make_env(cfg.env_kwargs(held_out=True)), seed=10_000 + cfg.train.seed)
    assert metrics["episode_reward"] == pytest.approx(meta["held_out_eval"]["mean_reward"], rel=1e-5)


def test_training_on_the_parallel_vector_env_learns_exactly_what_the_serial_one_learns(tmp_path):
    """`[train] parallel_env`: the sub-envs stepped on every core (numba prange) give each sub-env the serial
    env's numbers, so with one torch thread the trained weights are bit for bit the serial run's."""
    import torch

    from ev_gym.envs.vector_env import _loop_parallel, _loop_serial
    from ev_gym_agents.train import training_env

    cfg = small("preheat")
    weights = []
    for parallel in (False, True):
        run = replace(cfg, train=replace(cfg.train, parallel_env=parallel))
        env, _ = training_env(run)
        assert env.unwrapped.venv._loop is (_loop_parallel if parallel else _loop_serial)
        env.close()
        model, _ = train(run, out_dir=tmp_path / str(parallel), progress_bar=False)
        weights.append([p.detach().clone() for p in model.policy.parameters()])
    assert len(weights[0]) > 0
    assert all(torch.equal(a, b) for a, b in zip(*weights, strict=True))


def test_a_parallel_env_needs_the_project_vector_env():
    from ev_gym.errors import ConfigError

    with pytest.raises(ConfigError, match="parallel_env"):
        agent_config.TrainParams(vec_env="sb3", parallel_env=True)
