"""Batched EVColdCycle-v0: same trajectories as the single env, autoreset, determinism, fuzz (the SB3 adapter:
test_clients.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, VectorEnv

import ev_gym
from ev_gym.envs.vector_env import INFO_REWARD_KEYS
from ev_gym.errors import ConfigError
from ev_gym.simulate import simulate


@pytest.mark.parametrize("parallel", [False, True])
def test_sub_envs_follow_the_single_env_exactly(parallel):
    kwargs = dict(task="both", cycle="us06", ambient_temp_c=-15.0, initial_soc=0.7, preconditioning_s=30.0)
    n = 4
    venv = ev_gym.make_vec(n, parallel=parallel, **kwargs)
    assert isinstance(venv, VectorEnv) and venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    envs = [gym.make("EVColdCycle-v0", **kwargs) for _ in range(n)]
    vobs, _ = venv.reset(seed=0)
    sobs = np.stack([e.reset(seed=i)[0] for i, e in enumerate(envs)])
    np.testing.assert_array_equal(vobs, sobs)
    rng = np.random.default_rng(1)
    for t in range(630):  # 30 plugged + 600 driving, then one step into the next episode
        actions = rng.uniform(-1.2, 1.2, (n, 2)).astype(np.float32)
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(actions)
        for i, env in enumerate(envs):
            obs, rew, term, trunc, info = env.step(actions[i])
            assert (term, trunc) == (bool(vterm[i]), bool(vtrunc[i]))
            assert rew == vrew[i]
            for name, value in info["reward_terms"].items():
                assert vinfo[f"reward_{name}"][i] == value
            if term or trunc:
                np.testing.assert_array_equal(vinfo["final_obs"][i], obs)
                assert vinfo["episode_metrics"][i] == info["episode_metrics"]
                for name, value in info["reward_terms"].items():  # the ending step's info (Gymnasium's final_info)
                    assert vinfo["final_info"][f"reward_{name}"][i] == value
                obs, start = env.reset()  # the vector env has already reset this sub-env
                for key, value in start.items():  # its info now holds the next episode's start conditions
                    got = venv.run.cycle_names[vinfo["cycle_index"][i]] if key == "cycle" else vinfo[key][i]
                    assert got == value, key
                assert t == 629
            np.testing.assert_array_equal(vobs[i], obs)


def test_stock_through_vector_env_matches_simulate():
    venv = ev_gym.make_vec(2, task="regen_blend", cycle="hwfet", ambient_temp_c=-20.0, initial_soc=0.85)
    venv.reset(seed=0)
    ones = np.ones((2, 1), dtype=np.float32)
    for _ in range(765):
        _, _, term, trunc, info = venv.step(ones)
    assert trunc.all() and not term.any()
    ref = simulate("hwfet", ambient_temp_c=-20.0, initial_soc=0.85, trace=False).summary
    for m in info["episode_metrics"]:
        assert m["battery_energy_wh"] == pytest.approx(ref["battery_energy_kwh"] * 1000.0, rel=1e-12)


def test_same_seed_same_trajectories():
    def roll(seed):
        venv = ev_gym.make_vec(16, task="both", cycle="test", ambient_temp_c=(-25.0, 10.0), initial_soc=(0.3, 0.9),
                               preconditioning_s=10.0)
        obs, _ = venv.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(700):
            obs, rew, *_ = venv.step(rng.uniform(-1, 1, (16, 2)).astype(np.float32))
            out.append(obs)
            out.append(rew.astype(np.float32)[:, None])
        return out
    a, b, c = roll(5), roll(5), roll(6)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_random_action_fuzz_100k_steps_finite_and_inside_space():
    """100k+ env-steps over all tasks, ambient -25..45 degC, random actions (incl. out-of-box)."""
    total = 0
    for task in ("regen_blend", "preheat", "both"):
        for ambient, pre in (((-25.0, 0.0), 0.0), ((0.0, 45.0), 5.0)):
            venv = ev_gym.make_vec(128, task=task, cycle="test", ambient_temp_c=ambient, initial_soc=(0.12, 1.0),
                                   preconditioning_s=0.0 if task == "regen_blend" else pre)
            obs, _ = venv.reset(seed=total)
            rng = np.random.default_rng(total)
            for _ in range(140):
                actions = rng.uniform(-3, 3, venv.action_space.shape).astype(np.float32)
                obs, rew, term, trunc, info = venv.step(actions)
                assert np.isfinite(obs).all() and np.isfinite(rew).all()
                assert venv.observation_space.contains(obs)
                for key in INFO_REWARD_KEYS:
                    assert np.isfinite(info[key]).all()
                total += venv.num_envs
    assert total >= 100_000


def test_episode_end_infos_and_soc_termination():
    venv = ev_gym.make_vec(3, cycle="us06", initial_soc=0.102, soc_floor=0.1, ambient_temp_c=-20.0)
    venv.reset(seed=0)
    for _ in range(600):
        _, _, term, trunc, info = venv.step(np.ones((3, 1), dtype=np.float32))
        if term.any():
            break
    assert term.all() and "final_obs" in info and info["_episode_metrics"].all()
    assert info["episode_metrics"][0]["terminated"] and info["reward_soc_floor"][0] == -1.0
    assert (venv.episode_steps() == 0).all()


def test_bad_actions_and_arguments():
    venv = ev_gym.make_vec(4, task="both")
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((4, 2), dtype=np.float32))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(4, 2\)"):
        venv.step(np.zeros((4, 1), dtype=np.float32))
    bad = np.zeros((4, 2), dtype=np.float32)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf \(first at \(2, 1\)\)"):
        venv.step(bad)
    with pytest.raises(ConfigError, match="num_envs"):
        ev_gym.make_vec(0)
    with pytest.raises(ConfigError, match=r"unexpected keyword argument 'colour' \(unknown: \['colour'\]\)"):
        ev_gym.make_vec(2, colour="red")
    assert venv.bytes_per_env > 0


@pytest.mark.parametrize("battery_temp_c", [-30.0, 50.0, float("nan")])
def test_reset_to_rejects_a_battery_temperature_beyond_the_cell_tables(battery_temp_c):
    """The single env refuses an initial battery temperature outside the cell tables (-25..45 degC for i3_tum);
    `reset_to` does the same instead of letting the kernel clamp it."""
    venv = ev_gym.make_vec(1, task="preheat", cycle=["udds"], ambient_temp_c=[-20.0, 0.0], initial_soc=0.7,
                           preconditioning_s=[600.0, 1200.0])
    start = {"cycle": "udds", "ambient_temp_c": -10.0, "initial_soc": 0.7, "preconditioning_s": 600.0,
             "initial_battery_temp_c": battery_temp_c}
    with pytest.raises(ConfigError, match=r"initial_battery_temp_c = .* is outside this env's range \[-25.0, 45.0\]"):
        venv.reset_to([start])
    with pytest.raises(ConfigError, match="initial_battery_temp_c"):
        gym.make("EVColdCycle-v0", task="preheat", cycle="udds", ambient_temp_c=-10.0,
                 initial_battery_temp_c=battery_temp_c)
