"""The learning-curve command (agents/curves.py) on a tiny budget: files, columns, the share arithmetic."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("stable_baselines3")

from ev_gym_agents import curves  # noqa: E402


def test_share_of_gain_is_the_fraction_of_the_yardstick_gain_over_stock():
    assert curves.share_of_gain(-8.0, stock=-10.0, yardstick=-6.0) == 0.5
    assert curves.share_of_gain(-10.0, stock=-10.0, yardstick=-6.0) == 0.0
    assert curves.share_of_gain(-6.0, stock=-10.0, yardstick=-6.0) == 1.0
    assert curves.share_of_gain(-12.0, stock=-10.0, yardstick=-6.0) == -0.5
    assert math.isnan(curves.share_of_gain(-3.0, stock=-10.0, yardstick=-10.0))


def test_evaluation_points_cover_the_budget_then_ten_times_it_in_whole_rollouts():
    pts = curves.evaluation_points(1000, 10.0, 4, rollout=100)
    assert pts[:4] == [300, 500, 800, 1000] and pts[-1] == 10_000
    assert all(p % 100 == 0 for p in pts) and pts == sorted(set(pts))
    assert curves.evaluation_points(1000, 1.0, 2, rollout=64) == [512, 1024]


def test_curve_command_on_a_tiny_budget_writes_into_its_default_folder_under_the_current_directory(tmp_path,
                                                                                                   monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc = curves.main(["--task", "preheat", "--seeds", "0-1", "--timesteps", "128", "--n-envs", "8", "--scale", "2",
                      "--points", "2", "--temps", "-10", "--cycles", "us06"])
    assert rc == 0
    tmp_path = tmp_path / "out" / "curves"          # curves.DEFAULT_OUT, created with its parent
    rows = pd.read_csv(tmp_path / "curves_preheat.csv")
    summary = pd.read_csv(tmp_path / "curves_preheat_summary.csv")
    assert (tmp_path / "curves_preheat.png").stat().st_size > 0
    assert sorted(rows["seed"].unique()) == [0, 1]
    assert (rows["env_steps"] == rows["decisions"] * 120).all()      # preheat's action repeat
    assert rows.groupby("seed")["decisions"].max().eq(256).all()      # scale 2 x the 128-decision budget
    expected = (rows["held_out_reward"] - rows["stock_reward"]) / (rows["yardstick_reward"] - rows["stock_reward"])
    np.testing.assert_allclose(rows["share_of_gain"], expected, rtol=1e-12)
    means = rows.groupby("decisions")["share_of_gain"].mean().to_numpy()
    np.testing.assert_allclose(summary["share_mean"], means, rtol=1e-12)
    assert (summary["share_count"] == 2).all()
    # the DP's action set includes "heater off" (= stock for preheat): the yardstick is not below stock
    assert (rows["yardstick_reward"] >= rows["stock_reward"] - 1e-9).all()
    assert curves.main(["--task", "preheat", "--scale", "0.5", "--out", str(tmp_path)]) == 2


def test_a_missing_parent_of_the_given_curves_folder_is_an_error_before_any_training(tmp_path, capsys):
    missing = tmp_path / "no_such_parent" / "curves"
    assert curves.main(["--task", "preheat", "--out", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "does not exist" in err and "no_such_parent" in err
    assert not (tmp_path / "no_such_parent").exists()


def test_a_run_whose_policy_went_nan_is_reported_as_diverged_not_raised():
    import gymnasium as gym
    import torch as th
    from stable_baselines3 import PPO

    from ev_gym_agents.curves import learn_until_diverged

    env = gym.make("EVColdCycle-v0", task="preheat", cycle="us06", ambient_temp_c=-10.0, preconditioning_s=60.0)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=16, n_epochs=1, seed=0, device="cpu", use_sde=True,
                policy_kwargs={"net_arch": [8]})
    assert learn_until_diverged(model, 32) is True and model.num_timesteps == 32
    with th.no_grad():
        model.policy.log_std.fill_(float("nan"))   # what the all run showed past 4x its budget
    assert learn_until_diverged(model, 32) is False


def test_the_plot_marks_a_point_every_seed_diverged_by(tmp_path):
    from ev_gym_agents.config import load

    rows = pd.DataFrame({"task": "all", "seed": 0, "decisions": [10, 20, 40], "env_steps": [300, 600, 1200],
                         "budget_frac": [0.5, 1.0, 2.0], "held_out_reward": [-40.0, -35.0, np.nan],
                         "share_of_gain": [0.5, 0.8, np.nan]})
    summary = curves.summarise(rows)
    assert summary["share_count"].tolist() == [1, 1, 0] and math.isnan(summary["share_mean"].iloc[2])
    curves.plot(summary, {"stock": -50.0, "tuned_heuristic": -36.0, "yardstick": -30.0}, load("all_ppo"),
                tmp_path / "c.png", "optimum")
    assert (tmp_path / "c.png").stat().st_size > 10_000


def test_an_imitation_curve_fits_each_point_on_a_prefix_of_the_same_demonstrations(tmp_path):
    from dataclasses import replace

    from ev_gym_agents import config as agent_config

    cfg = agent_config.load("preheat_dp_bc")
    short = {"cycle": "udds", "ambient_temp_c": -15.0, "preconditioning_s": 600.0}
    cfg = replace(cfg, env={**cfg.env, **short}, imitation=replace(cfg.imitation, episodes=2, epochs=1),
                  train=replace(cfg.train, val_temps_c=(-20.0,)))
    paths = curves.run(cfg, seeds=[0], scale=2.0, points=1, temps_c=[-10.0], cycles=["us06"], yardstick="heuristic",
                       out_dir=tmp_path / "c")
    rows = pd.read_csv(paths["rows"])
    assert rows["demo_episodes"].tolist() == [2, 4] and rows["budget_frac"].tolist() == [1.0, 2.0]
    assert rows["env_steps"].tolist() == [2 * (600 + 1369), 4 * (600 + 1369)]   # one pair per second
    assert (rows["decisions"] == 0).all() and paths["plot"].stat().st_size > 0
    summary = pd.read_csv(paths["summary"])
    np.testing.assert_allclose(summary["share_mean"], rows["share_of_gain"], rtol=1e-12)
    assert curves.main(["--task", "preheat", "--config", "preheat_dp_bc", "--from-agents", str(tmp_path),
                        "--out", str(tmp_path / "d")]) == 2   # no recorded agents there: an error, not a traceback
