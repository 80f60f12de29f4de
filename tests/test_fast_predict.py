"""agents/fast_predict.py: the fast deterministic actions are SB3's own, bit for bit, for every shipped agent
(squashed gSDE and plain Gaussian policies), single and batched observations; anything else goes to SB3."""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402

from ev_gym.envs.observation import N_OBS  # noqa: E402
from ev_gym_agents.fast_predict import DeterministicActions, deterministic_actions  # noqa: E402
from ev_gym_agents.trained import find  # noqa: E402

OBS = np.random.default_rng(3).uniform(-1.5, 1.5, size=(64, N_OBS)).astype(np.float32)  # beyond the box too


@pytest.mark.parametrize("name", sorted(find()))
def test_shipped_agents_act_as_sb3s_predict(name):
    agent = find()[name][0]
    trusted = PPO.load(agent.zip_path, device="cpu")
    fast = DeterministicActions(trusted)
    assert fast.fast   # the shipped policies take the fast path
    n = trusted.observation_space.shape[0]
    np.testing.assert_array_equal(fast.predict(OBS[:, :n], deterministic=True)[0],
                                  trusted.predict(OBS[:, :n], deterministic=True)[0])
    single, state = fast.predict(OBS[0, :n], deterministic=True)
    np.testing.assert_array_equal(single, trusted.predict(OBS[0, :n], deterministic=True)[0])
    assert state is None and single.shape == trusted.action_space.shape


@pytest.mark.parametrize("policy_kwargs", [{}, {"squash_output": True}], ids=["gaussian", "gsde_tanh"])
def test_fresh_models_act_as_sb3s_predict_in_and_out_of_training_mode(policy_kwargs):
    env = gym.make("EVColdCycle-v0", task="all")
    model = PPO("MlpPolicy", env, use_sde=bool(policy_kwargs), policy_kwargs={"net_arch": [8], **policy_kwargs},
                n_steps=16, batch_size=16, seed=0, device="cpu")
    model.policy.set_training_mode(True)   # as after PPO.train: the fast path must switch to eval as SB3 does
    fast = DeterministicActions(model)
    actions = fast.predict(OBS, deterministic=True)[0]
    assert not model.policy.training
    np.testing.assert_array_equal(actions, model.predict(OBS, deterministic=True)[0])
    low, high = env.action_space.low, env.action_space.high
    assert np.all(actions >= low) and np.all(actions <= high)


def test_stochastic_and_malformed_calls_go_to_sb3():
    env = gym.make("EVColdCycle-v0", task="preheat")
    model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, n_steps=16, batch_size=16, seed=0, device="cpu")
    fast = DeterministicActions(model)
    model.set_random_seed(5)
    a = fast.predict(OBS, deterministic=False)[0]
    model.set_random_seed(5)
    np.testing.assert_array_equal(a, model.predict(OBS, deterministic=False)[0])
    with pytest.raises(ValueError):   # SB3's own error for an observation of the wrong shape
        fast.predict(OBS[:, :5], deterministic=True)
    assert fast.policy is model.policy   # other attributes are the model's


def test_the_wrapper_pickles_as_a_process_pool_or_ray_would_send_it():
    import pickle

    env = gym.make("EVColdCycle-v0", task="preheat")
    model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, n_steps=16, batch_size=16, seed=0, device="cpu")
    copy = pickle.loads(pickle.dumps(DeterministicActions(model)))
    np.testing.assert_array_equal(copy.predict(OBS, deterministic=True)[0], model.predict(OBS, deterministic=True)[0])


def test_the_scorers_wrap_sb3_models_once_and_leave_rules_alone():
    from ev_gym.benchmark.policy_catalog import builtin_policy

    env = gym.make("EVColdCycle-v0", task="preheat")
    model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, n_steps=16, batch_size=16, seed=0, device="cpu")
    wrapped = deterministic_actions(model)
    assert isinstance(wrapped, DeterministicActions) and deterministic_actions(wrapped) is wrapped
    rule = builtin_policy("tuned-heuristic", "preheat")
    assert deterministic_actions(rule) is rule
