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
