"""ev_gym/benchmark/trip_agnostic.py: the preheat floor. A heating that does not know the coming trip, chosen as
the best for the TRAINING cycles, closes less than half of the tuned heuristic -> DP optimum gap on the held-out
cold cells at 0 degC, while the same family chosen on the held-out cycles closes more than half: the target is
out of reach of a learner fitted on the training cycles because of what those cycles ask for, not because of the
family or the learner (docs/training.md, "The preheat floor")."""

import gymnasium as gym
import numpy as np
import pytest

from ev_gym.benchmark import trip_agnostic as ta
from ev_gym.benchmark.episodes import SEED_BASE, make_env, run_episode
from ev_gym.benchmark.protocol import load
from ev_gym.benchmark.table import target_table
from ev_gym.envs.env import CYCLE_SPLITS
from ev_gym.envs.policies import StockPolicy


def test_no_heating_time_is_the_stock_car_and_a_heating_time_heats_for_that_long():
    kwargs = {**load().env_kwargs("preheat"), "cycle": "us06", "ambient_temp_c": 0.0}
    env = make_env(kwargs)
    stock = run_episode(StockPolicy("preheat"), env, seed=SEED_BASE, trace=True)   # the benchmark's baseline
    none = run_episode(ta.HeatBeforeDeparture(0.0), env, seed=SEED_BASE, trace=True)
    ten_min = run_episode(ta.HeatBeforeDeparture(600.0), env, seed=SEED_BASE, trace=True)
    env.close()
    assert none[0]["episode_reward"] == stock[0]["episode_reward"]
    on = [s["battery_heater_command_w"] > 0 for s in ten_min[1]]
    assert sum(on) == 600 and on.index(True) == 1800 - 600   # the last 600 s of the 1800 s window, nothing after
    assert not any(s["battery_heater_command_w"] > 0 for s in none[1])


def test_one_observation_and_a_batch_give_the_same_action():
    env = gym.make("EVColdCycle-v0", task="preheat")
    obs, _ = env.reset(seed=0)
    env.close()
    policy = ta.HeatBeforeDeparture(1e9)
    assert policy.predict(obs)[0].shape == (1,) and policy.predict(obs[None])[0].shape == (1, 1)
    assert policy.predict(obs)[0][0] == policy.predict(obs[None])[0][0, 0] == 1.0


@pytest.mark.slow
def test_a_heating_chosen_on_the_training_cycles_closes_less_than_half_the_gap_at_0_degc():
    rows, made = ta.floor_rows(list(CYCLE_SPLITS["test"]), list(CYCLE_SPLITS["train"]), [0.0], range(3),
                               step_s=120.0, with_drive_rule=False)
    # the training cycles ask for less heat than the held-out ones: a learner fitted on them heats too little
    assert (made["pooled on training heat_s"] < made["pooled on held-out heat_s"]).all()
    training, held_out = (target_table(rows, learned=name) for name in ("pooled on training", "pooled on held-out"))
    assert training["cold_cells"] == 3 and len(training["closed"]) >= 2   # cells whose headroom excludes 0
    assert training["gap_closed_median"] < 0.5 <= held_out["gap_closed_median"]
    per_trip = rows[rows.policy == "per trip"].episode_reward.to_numpy()
    pooled = rows[rows.policy == "pooled on held-out"].episode_reward.to_numpy()
    assert np.all(per_trip >= pooled - 1e-9)
