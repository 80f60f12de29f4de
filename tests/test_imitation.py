"""agents/imitation.py: demonstrations are the benchmark's DP optimum replayed through gym.make on training-cycle
episodes only; the fit moves the deterministic action onto the expert's and keeps the best-scoring parameters;
an [imitation] config trains (no RL), records the fit and reloads through the agent loader as the same
deterministic policy."""

import json
import shutil
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch as th

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402

from ev_gym.envs.observation import OBS  # noqa: E402
from ev_gym.errors import ConfigError  # noqa: E402
from ev_gym_agents import config as agent_config  # noqa: E402
from ev_gym_agents.hidden_observations import hide  # noqa: E402
from ev_gym_agents.imitation import (  # noqa: E402
    DEMO_SEED_BASE,
    SQUASHED_TARGET_MAX,
    Demonstrations,
    clone,
    demonstrate,
    demonstration_episodes,
    fit_targets,
)

SHORT = {"cycle": "udds", "ambient_temp_c": -15.0, "preconditioning_s": 600.0}


def _model(task: str, squashed: bool = True) -> PPO:
    kwargs = {"use_sde": True, "policy_kwargs": {"net_arch": [16], "squash_output": True, "log_std_init": -2.0}} \
        if squashed else {"policy_kwargs": {"net_arch": [16]}}
    return PPO("MlpPolicy", gym.make("EVColdCycle-v0", task=task), n_steps=16, batch_size=16, seed=0, device="cpu",
               **kwargs)


def test_the_demonstration_episodes_are_training_cycles_over_the_ambient_range_and_differ_by_seed():
    cfg = agent_config.load("all_dp_bc")
    eps = demonstration_episodes(cfg, 8, seed=0)
    assert [kw["cycle"] for kw, _ in eps] == ["udds", "hwfet", "wltc3b", "nedc"] * 2
    assert all(-25.0 <= kw["ambient_temp_c"] <= 30.0 for kw, _ in eps)
    assert [s for _, s in eps] == [DEMO_SEED_BASE + j for j in range(8)]
    other = demonstration_episodes(cfg, 8, seed=1)
    assert {s for _, s in other}.isdisjoint(s for _, s in eps)
    assert [kw["ambient_temp_c"] for kw, _ in other] != [kw["ambient_temp_c"] for kw, _ in eps]
    held_out = replace(cfg, env={**cfg.env, "cycle": ["udds", "us06"]})
    with pytest.raises(ConfigError, match="held-out cycles.*us06"):
        demonstration_episodes(held_out, 2, seed=0)


def test_a_demonstration_is_the_dp_optimum_replayed_step_by_step():
    from ev_gym.benchmark import optimum as opt
    from ev_gym.benchmark.episodes import make_env, run_episode

    kwargs = {"task": "preheat", **SHORT}
    obs, actions, reward = demonstrate(kwargs, env_seed=7)
    env = make_env(kwargs)
    solved = opt.solve(env, 7, opt.grid_for("preheat"))
    assert reward == pytest.approx(solved.predicted_reward, abs=1e-9)   # the DP's own replay contract
    assert reward == run_episode(opt.Replay(solved.actions), env, seed=7)[0]["episode_reward"]
    assert len(obs) == len(actions) == len(solved.actions)
    np.testing.assert_array_equal(actions, solved.actions)
    np.testing.assert_array_equal(obs[0], env.reset(seed=7)[0])          # the observation before each action
    assert actions[:, 0].max() > 0.0                                     # the optimum heats at -15 degC


def _demos(n: int, target: float) -> Demonstrations:
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1.0, 1.0, size=(n, 22)).astype(np.float32)
    return Demonstrations(observations=obs, actions=np.full((n, 1), target, dtype=np.float32),
                          episode_rewards=np.zeros(1), episodes=({},))


def test_the_fit_moves_the_deterministic_action_onto_the_experts():
    model = _model("preheat")
    demos = _demos(512, 0.6)
    x = th.as_tensor(demos.observations)
    with th.no_grad():
        before = float(((model.policy._predict(x, deterministic=True) - 0.6) ** 2).mean())
    params = agent_config.ImitationParams(epochs=40, batch_size=64, learning_rate=3e-3, eval_every_epochs=40)
    record = clone(model.policy, demos, params, seed=0)
    after = model.predict(demos.observations, deterministic=True)[0]
    assert before > 0.01 and float(((after - 0.6) ** 2).mean()) < 1e-3, (before, after[:4])
    assert record["selected_epoch"] == 40 and record["evaluations"][0]["mse"] < before


def test_the_targets_move_a_bound_beyond_it_and_stay_inside_for_a_squashed_policy_by_hand():
    actions = np.array([[-1.0, -0.5, 1.0], [0.0, 0.999, -1.0]], dtype=np.float32)
    np.testing.assert_array_equal(fit_targets(actions, 1.25, squashed=False).numpy(),
                                  np.array([[-1.25, -0.5, 1.25], [0.0, 0.999, -1.25]], dtype=np.float32))
    np.testing.assert_allclose(fit_targets(actions, 1.25, squashed=True).numpy(),
                               [[-SQUASHED_TARGET_MAX, -0.5, SQUASHED_TARGET_MAX], [0.0, SQUASHED_TARGET_MAX,
                                                                                      -SQUASHED_TARGET_MAX]])


def test_an_expert_at_a_bound_is_reproduced_exactly_by_the_clipped_mean():
    """A heater the DP keeps off: fitted at -1.25, the clipped action is -1 (share 0), not a leak just above it."""
    model = _model("preheat", squashed=False)
    demos = _demos(512, -1.0)
    params = agent_config.ImitationParams(epochs=40, batch_size=64, learning_rate=3e-3, eval_every_epochs=40)
    clone(model.policy, demos, params, seed=0)
    assert (model.predict(demos.observations, deterministic=True)[0] == -1.0).all()


def test_the_fit_keeps_the_parameters_that_scored_best():
    model = _model("preheat")
    demos = _demos(256, -0.8)
    scores = iter([5.0, 1.0, 3.0])   # evaluation 1 (epoch 1) scores best
    kept = {}

    def score(policy):
        kept.setdefault(len(kept), {k: v.clone() for k, v in policy.state_dict().items()})
        return next(scores)

    params = agent_config.ImitationParams(epochs=3, batch_size=64, learning_rate=1e-2, eval_every_epochs=1)
    record = clone(model.policy, demos, params, seed=0, score=score)
    assert record["selected_epoch"] == 1 and [e["val_mean_reward"] for e in record["evaluations"]] == [5, 1, 3]
    for key, value in model.policy.state_dict().items():
        assert th.equal(value, kept[0][key]), key


def test_an_imitation_config_trains_records_the_fit_and_reloads_as_the_same_policy(tmp_path):
    from ev_gym_agents.train import train
    from ev_gym_agents.trained import TrainedAgents

    cfg = agent_config.load("preheat_dp_bc")
    cfg = replace(cfg, name="preheat-bc-test", env={**cfg.env, **SHORT}, eval_env={**cfg.eval_env, **SHORT},
                  imitation=replace(cfg.imitation, episodes=2, epochs=2, eval_every_epochs=1),
                  train=replace(cfg.train, val_temps_c=(-20.0,), curve_temps_c=()))
    model, meta = train(cfg, out_dir=tmp_path, progress_bar=False)
    record = meta["imitation"]
    assert meta["timesteps"] == 0 and record["n_episodes"] == 2 and len(record["evaluations"]) == 2
    assert record["n_pairs"] == 2 * (600 + 1369)   # plugged window + udds, one pair per second
    selection = meta["validation_selection"]
    assert selection["selected"] == "final model" and selection["selected_timesteps"] == 0
    kept = record["evaluations"][record["selected_epoch"] - 1]["val_mean_reward"]
    assert selection["selected_val_mean_reward"] == pytest.approx(kept, abs=1e-9)
    saved = json.loads((tmp_path / "preheat-bc-test_s0.json").read_text())
    assert saved["imitation"]["episodes"][0]["cycle"] == "udds" and saved["config"]["imitation"]["episodes"] == 2
    agents = tmp_path / "agents"
    agents.mkdir()
    for suffix in (".zip", ".json"):
        shutil.copy(tmp_path / f"preheat-bc-test_s0{suffix}", agents / f"preheat-bc-test_s0{suffix}")
    loaded, _ = TrainedAgents(directory=agents).load("preheat-bc-test", 0)   # what the benchmark calls
    assert saved["hidden_observations"] == ["progress_frac"]   # the config hides it: the loader does too
    obs = np.stack([gym.make("EVColdCycle-v0", task="preheat", **SHORT).reset(seed=s)[0] for s in range(6)])
    obs[:, OBS.progress_frac] = np.linspace(0.0, 1.0, len(obs))
    expected = model.predict(hide(obs, (OBS.progress_frac,)), deterministic=True)[0]
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)   # deterministic


@pytest.mark.parametrize("table, match", [({"source": "mpc"}, "source"), ({"episodes": 0}, "episodes"),
                                          ({"epochs": 1.5}, "epochs"), ({"learning_rate": 0.0}, "learning_rate"),
                                          ({"bound_target": 0.9}, "bound_target")])
def test_bad_imitation_settings_are_config_errors(table, match):
    with pytest.raises(ConfigError, match=match):
        agent_config.ImitationParams(**table)


def test_no_rl_without_imitation_and_imitation_only_into_ppo_are_config_errors():
    base = {"name": "x", "task": "preheat", "algo": "ppo", "train": {"total_timesteps": 0}}
    with pytest.raises(ConfigError, match="total_timesteps = 0 trains nothing"):
        agent_config.config_from_dict(base)
    with pytest.raises(ConfigError, match=r"\[imitation\] clones into a PPO policy"):
        agent_config.config_from_dict({**base, "algo": "sac", "imitation": {}})
    with pytest.raises(ConfigError, match="residual agent outputs corrections"):
        agent_config.config_from_dict({**base, "imitation": {},
                                       "train": {"total_timesteps": 0, "residual_on": "tuned-heuristic"}})
    assert agent_config.config_from_dict({**base, "imitation": {}}).imitation.episodes == 80
