"""Validation episodes at vector speed (agents/validation.py): all episodes in one vector env, each sub-env reset to
its episode's start, score the same as the episodes run one by one through gym.make like the benchmark."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from ev_gym import make_vec  # noqa: E402
from ev_gym.errors import ConfigError  # noqa: E402
from ev_gym_agents import config as agent_config  # noqa: E402
from ev_gym_agents.trained import TRAINED_DIR  # noqa: E402
from ev_gym_agents.validation import VectorValidation, per_episode_rewards, validation_episodes  # noqa: E402


def _shipped(name: str):
    return agent_config.algo_class("ppo").load(TRAINED_DIR / f"{name}_s0.zip", device="cpu")


class RowByRow:
    """`policy` called on one observation at a time (the per-episode run's arithmetic: torch's float32 matmul
    rounds a batch of rows differently from a single row, by up to one float32 ulp of an action)."""

    def __init__(self, policy):
        self.policy = policy

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.stack([self.policy.predict(row, deterministic=deterministic)[0] for row in obs]), None


def _short_all():
    """The all-ppo validation set on the two shortest training cycles x a cold and a mild temperature, the plugged
    window drawn per episode from 600-1200 s (the shipped 600-3600 s, shortened for the test's time)."""
    cfg = agent_config.load("all_ppo")
    return replace(cfg, env={**cfg.env, "cycle": ["hwfet", "nedc"], "preconditioning_s": [600.0, 1200.0]},
                   train=replace(cfg.train, val_temps_c=(-20.0, 10.0)))


def test_vectorised_validation_scores_every_episode_as_the_per_episode_run():
    cfg = _short_all()
    policy = _shipped("all-ppo")
    validation = VectorValidation(cfg)
    assert validation.n_episodes == len(validation_episodes(cfg)) == 4
    assert len({st["preconditioning_s"] for st in validation.starts}) > 1    # the window range is drawn per episode
    reference = per_episode_rewards(policy, cfg)
    assert np.unique(np.round(reference, 6)).size == 4                       # four different episodes
    # same policy arithmetic (one row per call): the vectorised episodes are the per-episode ones
    np.testing.assert_allclose(validation.rewards(RowByRow(policy)), reference, rtol=0.0, atol=1e-9)
    # one batched policy call per second for all episodes (what training uses): torch's batched float32 rounding
    # moves an action by <= 1 ulp, an episode reward by < 1e-6 relative
    batched = validation.rewards(policy)
    np.testing.assert_allclose(batched, reference, rtol=1e-6)
    np.testing.assert_array_equal(validation.rewards(policy), batched)      # the same episodes every evaluation


def test_reset_to_starts_each_sub_env_where_the_single_env_starts():
    kwargs = {"task": "preheat", "cycle": ["udds", "nedc"], "ambient_temp_c": [-20.0, 0.0], "initial_soc": 0.7,
              "preconditioning_s": [600.0, 1200.0]}
    venv = make_vec(2, **kwargs)
    starts = [{"cycle": "nedc", "ambient_temp_c": -20.0, "initial_soc": 0.7, "preconditioning_s": 900.0,
               "initial_battery_temp_c": -20.0},
              {"cycle": "udds", "ambient_temp_c": -5.0, "initial_soc": 0.7, "preconditioning_s": 600.0,
               "initial_battery_temp_c": -5.0}]
    obs, info = venv.reset_to(starts)
    assert set(info) == set(venv.reset(seed=1)[1])                    # the reset info's keys, start conditions included
    obs, info = venv.reset_to(starts)
    assert info["cycle_index"].tolist() == [venv.run.cycle_names.index(st["cycle"]) for st in starts]
    np.testing.assert_array_equal(info["ambient_temp_c"], [-20.0, -5.0])
    for i, start in enumerate(starts):
        single = make_vec(1, **{**kwargs, "cycle": start["cycle"], "ambient_temp_c": start["ambient_temp_c"],
                                "preconditioning_s": start["preconditioning_s"]})
        np.testing.assert_array_equal(obs[i], single.reset(seed=0)[0][0])
    steps = [int(venv.episode_steps()[i]) for i in range(2)]
    assert steps == [0, 0]


@pytest.mark.parametrize("bad, match", [
    ({"cycle": "us06"}, "not one of this env's cycles"),
    ({"ambient_temp_c": 5.0}, "ambient_temp_c = 5.0 is outside"),
    ({"preconditioning_s": 100.0}, "preconditioning_s = 100.0 is outside"),
])
def test_reset_to_rejects_a_start_outside_the_env_naming_it(bad, match):
    venv = make_vec(1, task="preheat", cycle=["udds"], ambient_temp_c=[-20.0, 0.0], initial_soc=0.7,
                    preconditioning_s=[600.0, 1200.0])
    start = {"cycle": "udds", "ambient_temp_c": -10.0, "initial_soc": 0.7, "preconditioning_s": 600.0,
             "initial_battery_temp_c": -10.0, **bad}
    with pytest.raises(ConfigError, match=match):
        venv.reset_to([start])
    with pytest.raises(ConfigError, match="2 starts for 1 sub-envs"):
        venv.reset_to([start, start])
