"""The MPC reference (ev_gym.benchmark.mpc): behind the same `predict` in every task, re-optimised every decision
interval with the kernel as its model, and its choice is the best candidate over the horizon."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ev_gym.benchmark.episodes import make_env, run_episode
from ev_gym.benchmark.mpc import MPCPolicy, MPCSettings
from ev_gym.benchmark.protocol import load as load_protocol
from ev_gym.benchmark.protocol import protocol_from_dict, task_env_kwargs
from ev_gym.errors import ConfigError


def _kwargs(task: str, ambient_c: float = 0.0) -> dict:
    return {**task_env_kwargs(task), "cycle": "us06", "ambient_temp_c": ambient_c}


@pytest.mark.parametrize("task", ["regen_blend", "preheat", "both", "cabin", "all"])
def test_mpc_runs_behind_predict_in_every_task(task):
    kwargs = _kwargs(task)
    env = make_env(kwargs)
    mpc = MPCPolicy(kwargs, MPCSettings(horizon_s=60.0, interval_s=60.0))
    metrics, rows = run_episode(mpc, env, seed=1000, trace=True)
    steps = len(rows)
    assert math.isfinite(metrics["episode_reward"]) and steps == metrics["preconditioning_s"] + 600
    actions = np.array([[r[k] for k in r if k.startswith("action_")] for r in rows])
    assert actions.shape[1] == env.action_space.shape[0] and np.abs(actions).max() <= 1.0
    expected = 0 if mpc.rows.shape[0] == 1 else math.ceil(steps / 60)   # regen_blend: nothing held to plan
    assert len(mpc.decision_ms) == expected and all(ms > 0 for ms in mpc.decision_ms)
    assert mpc.max_correction < 1e-3   # the model's one-step prediction of the measured states (float32 obs)


def test_the_first_decision_is_the_best_constant_row_over_the_horizon():
    """Plugged in, the horizon runs to the departure plus horizon_s: the MPC's first row must be the best of its
    candidates held for that long, each scored by the unchanged env."""
    kwargs = {**_kwargs("cabin", 10.0), "preconditioning_s": 300.0}   # 10 degC: no plating-risk step
    mpc = MPCPolicy(kwargs, MPCSettings(horizon_s=60.0, interval_s=30.0))
    env = make_env(kwargs)
    obs, _ = env.reset(seed=1000)
    chosen = mpc.predict(obs)[0]
    totals = []
    for row in mpc.rows:
        env.reset(seed=1000)
        totals.append(sum(env.step(row)[1] for _ in range(300 + 60)))
    assert np.array_equal(chosen, mpc.rows[int(np.argmax(totals))])
    assert len(set(np.round(totals, 6))) > 1     # the candidates differ: the choice means something


def test_plugged_in_the_mpc_re_plans_only_every_plugged_interval():
    """Decision steps: every plugged_interval_s from the start while plugged in (k < departure), every
    interval_s (counted from the start) once driving; the first decision is the same as with one interval."""
    kwargs = {**_kwargs("cabin", -20.0), "preconditioning_s": 1234.0}
    settings = MPCSettings(horizon_s=60.0, interval_s=30.0, plugged_interval_s=300.0)
    env = make_env(kwargs)
    mpc = MPCPolicy(kwargs, settings)
    metrics, _ = run_episode(mpc, env, seed=1000)
    n_pre, n_steps = 1234, 1234 + 600
    expected = len(range(0, n_pre, 300)) + len([k for k in range(n_pre, n_steps) if k % 30 == 0])
    assert expected == 5 + 20 and len(mpc.decision_ms) == expected
    assert [settings.decides_at(k, n_pre, 1.0) for k in (0, 30, 300, 1200, 1230, 1234, 1260)] == [
        True, False, True, True, False, False, True]
    obs, _ = env.reset(seed=1000)
    every_30 = MPCPolicy(kwargs, MPCSettings(horizon_s=60.0, interval_s=30.0))
    assert np.array_equal(every_30.predict(obs)[0], MPCPolicy(kwargs, settings).predict(obs)[0])
    assert MPCSettings(interval_s=30.0).decides_at(1230, n_pre, 1.0)   # None: the driving interval throughout


def test_the_protocol_sets_the_mpc_horizon_and_rejects_unknown_keys():
    assert load_protocol().mpc == MPCSettings(horizon_s=120.0, interval_s=30.0, plugged_interval_s=300.0)
    base = {"held_out_cycles": "test", "temps_c": [0.0], "seeds": 1, "tasks": {"preheat": {}}}
    assert protocol_from_dict({**base, "mpc": {"horizon_s": 300.0}}).mpc.horizon_s == 300.0
    with pytest.raises(ConfigError, match=r"\[mpc\].*horizon"):
        protocol_from_dict({**base, "mpc": {"horizon": 300.0}})
    with pytest.raises(ConfigError, match="interval_s"):
        protocol_from_dict({**base, "mpc": {"interval_s": -1.0}})
    with pytest.raises(ConfigError, match="plugged_interval_s"):
        protocol_from_dict({**base, "mpc": {"plugged_interval_s": 0.0}})
