"""agents/bounded_policy.py: the Gaussian mean is mean_bound * tanh(raw) (hand-computed), the edges stay
reachable as deterministic actions, the std keeps the stated share of samples inside the range at the bound and
never falls below its floor, and a saved model loads without unpickling and takes the fast deterministic path
with SB3's own actions."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402

from ev_gym.envs.observation import N_OBS  # noqa: E402
from ev_gym_agents.bounded_policy import BoundedMeanPolicy  # noqa: E402
from ev_gym_agents.fast_predict import DeterministicActions  # noqa: E402
from ev_gym_agents.safe_load import load_without_unpickling  # noqa: E402

OBS = np.random.default_rng(4).uniform(-1.0, 1.0, size=(256, N_OBS)).astype(np.float32)


def _model(task: str = "all", bound: float = 1.2, log_std_init: float = -1.0) -> PPO:
    env = gym.make("EVColdCycle-v0", task=task)
    return PPO(BoundedMeanPolicy, env, n_steps=16, batch_size=16, seed=0, device="cpu",
               policy_kwargs={"net_arch": [8], "mean_bound": bound, "log_std_init": log_std_init})


def _inflate(model: PPO, gain: float) -> None:
    with th.no_grad():
        linear = model.policy.action_net[0]
        linear.weight.mul_(gain / linear.weight.abs().max())
        linear.bias.zero_()


def test_the_mean_is_bound_times_tanh_of_the_linear_output():
    model = _model()
    _inflate(model, 50.0)
    policy = model.policy
    with th.no_grad():
        obs = th.as_tensor(OBS)
        latent = policy.mlp_extractor.forward_actor(policy.extract_features(obs, policy.pi_features_extractor))
        linear = policy.action_net[0]
        by_hand = 1.2 * np.tanh(latent.numpy() @ linear.weight.numpy().T + linear.bias.numpy())
        mean = policy.get_distribution(obs).distribution.loc.numpy()
    np.testing.assert_allclose(mean, by_hand, rtol=1e-5, atol=1e-6)
    assert np.abs(mean).max() <= 1.2 and np.abs(mean).max() > 1.0   # bounded, and past the edge
    actions = model.predict(OBS, deterministic=True)[0]
    assert actions.max() == 1.0 and actions.min() == -1.0   # the edges are deterministic actions


def test_at_the_bound_the_stated_share_of_samples_stays_inside_the_range():
    model = _model(task="preheat")
    with th.no_grad():
        model.policy.action_net[0].weight.zero_()
        model.policy.action_net[0].bias.fill_(20.0)   # mean = 1.2 * tanh(20) = 1.2 for every observation
    model.set_random_seed(1)
    obs = np.repeat(OBS[:1], 20000, axis=0)
    actions = model.predict(obs, deterministic=False)[0][:, 0]
    std = math.exp(-1.0)
    inside = 0.5 * (1.0 + math.erf((1.0 - 1.2) / std / math.sqrt(2.0)))   # P(sample < 1) = 0.293
    assert abs(np.mean(actions < 1.0) - inside) < 0.015
    assert actions.max() == 1.0   # the rest clipped to the edge


def test_a_saved_model_loads_without_unpickling_and_acts_as_sb3s_predict(tmp_path):
    model = _model()
    _inflate(model, 5.0)
    model.save(tmp_path / "bounded.zip")
    env = gym.make("EVColdCycle-v0", task="all")
    safe = load_without_unpickling(tmp_path / "bounded.zip", PPO, env.observation_space, env.action_space)
    assert type(safe.policy) is BoundedMeanPolicy and safe.policy.mean_bound == 1.2
    fast = DeterministicActions(safe)
    assert fast.fast
    expected = model.predict(OBS, deterministic=True)[0]
    np.testing.assert_array_equal(fast.predict(OBS, deterministic=True)[0], expected)
    np.testing.assert_array_equal(safe.predict(OBS, deterministic=True)[0], expected)


@pytest.mark.parametrize("kwargs, match", [({"use_sde": True}, "use_sde must be False"),
                                           ({"mean_bound": 1.0}, "must exceed 1"),
                                           ({"min_std": 0.0}, "must be > 0")])
def test_settings_that_defeat_the_bound_are_refused(kwargs, match):
    env = gym.make("EVColdCycle-v0", task="preheat")
    policy_kwargs = {"net_arch": [8], **{k: v for k, v in kwargs.items() if k != "use_sde"}}
    with pytest.raises(ValueError, match=match):
        PPO(BoundedMeanPolicy, env, n_steps=16, batch_size=16, device="cpu", use_sde=kwargs.get("use_sde", False),
            policy_kwargs=policy_kwargs)


def test_the_std_does_not_fall_below_its_floor():
    model = _model(task="preheat")
    with th.no_grad():
        model.policy.log_std.fill_(-5.0)   # what PPO drifts towards without a floor
        dist = model.policy.get_distribution(th.as_tensor(OBS[:4])).distribution
    np.testing.assert_allclose(dist.scale.numpy(), 0.3, rtol=1e-6)


def test_an_agent_config_naming_it_trains_saves_and_reloads_through_the_agent_loader(tmp_path):
    import json
    import shutil
    from dataclasses import replace

    from ev_gym_agents import config as agent_config
    from ev_gym_agents.train import train
    from ev_gym_agents.trained import TrainedAgents

    cfg = agent_config.load("preheat_ppo")
    env = {"cycle": "us06", "ambient_temp_c": -10.0, "preconditioning_s": 60.0}
    ppo = {**cfg.algo_kwargs, "policy": "BoundedMeanPolicy", "use_sde": False, "n_steps": 64, "batch_size": 32,
           "n_epochs": 1, "policy_kwargs": {"net_arch": [8], "mean_bound": 1.5, "min_std": 0.2}}
    cfg = replace(cfg, env={**cfg.env, **env}, eval_env={**cfg.eval_env, **env}, algo_kwargs=ppo,
                  train=replace(cfg.train, total_timesteps=256, n_envs=4, val_freq=0, eval_freq=0,
                                checkpoint_freq=0, action_repeat=4))
    model, meta = train(cfg, out_dir=tmp_path, progress_bar=False)
    assert type(model.policy) is BoundedMeanPolicy and meta["vec_env"] == "project"
    assert json.loads((tmp_path / "preheat-ppo_s0.json").read_text())["config"]["ppo"]["policy"] == \
        "BoundedMeanPolicy"
    agents = tmp_path / "agents"
    agents.mkdir()
    for suffix in (".zip", ".json"):
        shutil.copy(tmp_path / f"preheat-ppo_s0{suffix}", agents / f"preheat-ppo_s0{suffix}")
    loaded, seed = TrainedAgents(directory=agents).load("preheat-ppo", 0)   # what the benchmark calls
    assert seed == 0 and type(loaded.policy) is BoundedMeanPolicy
    assert loaded.policy.mean_bound == 1.5 and loaded.policy.min_std == 0.2
    np.testing.assert_array_equal(loaded.predict(OBS[:, :N_OBS], deterministic=True)[0],
                                  model.predict(OBS[:, :N_OBS], deterministic=True)[0])


def test_a_model_trained_from_the_repository_root_loads_too(tmp_path):
    """`python -m agents.train` records the policy class's module as agents.bounded_policy."""
    import json
    import zipfile

    model = _model()
    model.save(tmp_path / "installed.zip")
    with zipfile.ZipFile(tmp_path / "installed.zip") as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    assert data["policy_class"]["__module__"] == "ev_gym_agents.bounded_policy"
    data["policy_class"]["__module__"] = "agents.bounded_policy"
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(tmp_path / "repo.zip", "w") as archive:
        for name, blob in members.items():
            archive.writestr(name, blob)
    env = gym.make("EVColdCycle-v0", task="all")
    safe = load_without_unpickling(tmp_path / "repo.zip", PPO, env.observation_space, env.action_space)
    assert type(safe.policy) is BoundedMeanPolicy
    np.testing.assert_array_equal(safe.predict(OBS, deterministic=True)[0], model.predict(OBS, deterministic=True)[0])
