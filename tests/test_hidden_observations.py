"""agents/hidden_observations.py: `[train].hide_observations` entries reach the agent as 0 in training (the SB3
vector env), in the DP demonstrations and wherever it acts (validation, the benchmark's loader); everything else
in the observation is untouched; bad names are config errors naming the key."""

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402

from ev_gym.envs.observation import OBS  # noqa: E402
from ev_gym.errors import ConfigError  # noqa: E402
from ev_gym_agents import config as agent_config  # noqa: E402
from ev_gym_agents.fast_predict import deterministic_actions  # noqa: E402
from ev_gym_agents.hidden_observations import HiddenObservationsPolicy, hidden_indices, hide  # noqa: E402

SHORT = {"cycle": "udds", "ambient_temp_c": -15.0, "preconditioning_s": 600.0}


def _mid_episode_observations(n_steps: int = 700) -> np.ndarray:
    """Observations of a preheat episode every 100 steps (plugged and driving; progress_frac from 0 upwards)."""
    env = gym.make("EVColdCycle-v0", task="preheat", **SHORT)
    obs, _ = env.reset(seed=3)
    out = []
    for k in range(n_steps):
        if k % 100 == 0:
            out.append(obs)
        obs, *_ = env.step(np.array([0.5], dtype=np.float32))
    env.close()
    return np.array(out, dtype=np.float32)


def test_hide_zeroes_the_named_entries_only_by_hand():
    obs = np.arange(2 * len(OBS), dtype=np.float32).reshape(2, -1) + 1.0
    out = hide(obs, hidden_indices(["progress_frac", "soc"]))
    assert out[:, OBS.progress_frac].tolist() == [0.0, 0.0] and out[:, OBS.soc].tolist() == [0.0, 0.0]
    keep = [i for i in range(len(OBS)) if i not in (OBS.progress_frac, OBS.soc)]
    np.testing.assert_array_equal(out[:, keep], obs[:, keep])
    assert obs[0, OBS.progress_frac] == OBS.progress_frac + 1.0   # a copy: the caller's array is unchanged


def test_a_wrapped_model_acts_on_the_hidden_view_even_through_the_fast_path():
    model = PPO("MlpPolicy", gym.make("EVColdCycle-v0", task="preheat"), n_steps=16, batch_size=16, seed=0,
                device="cpu", policy_kwargs={"net_arch": [16]})
    obs = _mid_episode_observations()
    assert np.ptp(obs[:, OBS.progress_frac]) > 0.1
    policy = HiddenObservationsPolicy(model, hidden_indices(["progress_frac"]))
    expected = model.predict(hide(obs, (OBS.progress_frac,)), deterministic=True)[0]
    for acting in (policy, deterministic_actions(policy)):   # what the episode scorers call
        np.testing.assert_allclose(acting.predict(obs, deterministic=True)[0], expected, rtol=0, atol=1e-6)
    shifted = obs.copy()
    shifted[:, OBS.progress_frac] = 0.9
    np.testing.assert_array_equal(policy.predict(shifted)[0], policy.predict(obs)[0])
    assert not np.allclose(model.predict(shifted, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_the_training_env_and_the_demonstrations_show_the_agent_the_hidden_view():
    from ev_gym_agents.imitation import demonstrations
    from ev_gym_agents.train import training_env

    cfg = agent_config.load("preheat_dp_bc")
    assert cfg.train.hide_observations == ("progress_frac",)
    cfg = replace(cfg, env={**cfg.env, **SHORT})
    env, _ = training_env(cfg)
    obs = env.reset()
    for _ in range(650):   # past the plugged window into the drive
        obs, _, _, _ = env.step(np.zeros((env.num_envs, 1), dtype=np.float32))
        assert not obs[:, OBS.progress_frac].any()
    assert obs[:, OBS.speed_mps].any() or obs[:, OBS.target_speed_10s_mps].any()   # the rest is the env's
    env.close()
    demos = demonstrations(cfg, 1, seed=0)
    assert not demos.observations[:, OBS.progress_frac].any()
    assert np.ptp(demos.observations[:, OBS.time_to_departure_s]) > 0.1


@pytest.mark.parametrize("value, match", [(["progress"], "'progress' is not an observation entry"),
                                          (["soc", "soc"], "listed twice"),
                                          ("progress_frac", "must be a list of names")])
def test_bad_hidden_names_are_config_errors(value, match):
    with pytest.raises(ConfigError, match=match):
        agent_config.config_from_dict({"name": "x", "task": "preheat", "algo": "ppo",
                                       "train": {"hide_observations": value}})
