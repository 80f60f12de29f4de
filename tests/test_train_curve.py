"""The held-out learning curve a training run records (`[train].curve_temps_c`, agents/train.py held_out_curve):
scored at every validation evaluation and for the final model, never used to select, the same scores as the
curves command's episode-by-episode held-out run; `curves --from-agents` turns it into the curve files."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("stable_baselines3")

from ev_gym.errors import ConfigError  # noqa: E402
from ev_gym_agents import config as agent_config  # noqa: E402
from ev_gym_agents import curves  # noqa: E402
from ev_gym_agents.held_out import HeldOut  # noqa: E402
from ev_gym_agents.train import train  # noqa: E402

CURVE_TEMPS = (-10.0,)


def tiny_preheat(*, curve: bool, val_freq: int) -> agent_config.AgentConfig:
    """preheat_ppo on 8 envs for 3 rollouts, validation on one short training cycle x one temperature, the held-out
    curve on the shortest held-out cycle (us06) at -10 degC."""
    cfg = agent_config.load("preheat_ppo")
    tp = replace(cfg.train, n_envs=8, total_timesteps=192, val_freq=val_freq, val_temps_c=(0.0,), eval_freq=0,
                 n_eval_episodes=1, curve_temps_c=CURVE_TEMPS if curve else ())
    algo = {**cfg.algo_kwargs, "batch_size": 32}
    return replace(cfg, train=tp, env={**cfg.env, "cycle": ["hwfet"]}, eval_env={**cfg.eval_env, "cycle": "us06"},
                   algo_kwargs=algo)


def test_the_recorded_curve_scores_the_held_out_episodes_and_never_selects(tmp_path):
    cfg = tiny_preheat(curve=True, val_freq=64)
    model, meta = train(cfg, out_dir=tmp_path, progress_bar=False)
    rec, sel = meta["held_out_curve"], meta["validation_selection"]
    # three validation evaluations (every 64 decisions = one 8 x 8 rollout); the last one, before the last update,
    # is replaced by the final model at the same decision count
    assert rec["timesteps"] == [64, 128, 192]
    assert rec["episodes"] == ["us06@-10"] and rec["env_seed"] == 1000
    # scoring only: the selection is the best validation score (checkpoints and final model), whatever the curve
    val = np.load(tmp_path / "preheat-ppo_s0_work" / "validation" / "evaluations.npz")["results"].mean(axis=1)
    assert sel["selected_val_mean_reward"] == max(*val, sel["final_val_mean_reward"])
    # the saved model's point (the last one = the final model, or the selected checkpoint's evaluation) is its score
    # as the curves command scores it (one episode through gym.make)
    held_out = HeldOut.build(cfg, temps_c=list(CURVE_TEMPS), cycles=None)
    assert held_out.labels == rec["episodes"]
    at = -1 if sel["selected"] == "final model" else rec["timesteps"].index(sel["selected_timesteps"])
    if sel["selected"] == "final model" or at < len(rec["timesteps"]) - 1:
        assert rec["mean_reward"][at] == pytest.approx(held_out.mean_reward(model), rel=1e-6)
    _, plain = train(tiny_preheat(curve=False, val_freq=64), out_dir=tmp_path / "plain", progress_bar=False)
    assert plain["held_out_curve"] is None


@pytest.mark.parametrize("val_freq", [10_000, 0])
def test_a_run_shorter_than_val_freq_or_without_validation_records_the_final_model_only(tmp_path, val_freq):
    model, meta = train(tiny_preheat(curve=True, val_freq=val_freq), out_dir=tmp_path, progress_bar=False)
    rec = meta["held_out_curve"]
    assert rec["timesteps"] == [meta["timesteps"]] and len(rec["mean_reward"]) == 1
    if not val_freq:   # no selection: the saved model is the final one
        held_out = HeldOut.build(tiny_preheat(curve=True, val_freq=0), temps_c=list(CURVE_TEMPS), cycles=None)
        assert rec["mean_reward"][0] == pytest.approx(held_out.mean_reward(model), rel=1e-6)


def test_curves_from_agents_writes_the_recorded_curve_against_the_references(tmp_path):
    cfg = tiny_preheat(curve=True, val_freq=64)
    _, meta = train(cfg, out_dir=tmp_path / "agents", progress_bar=False)
    (tmp_path / "agents" / "preheat-ppo_s1.json").write_text(json.dumps({**meta, "seed": 1}))
    paths = curves.run_recorded(cfg, tmp_path / "agents", temps_c=list(CURVE_TEMPS), cycles=None,
                                yardstick="heuristic", out_dir=tmp_path / "out")
    rows, summary = pd.read_csv(paths["rows"]), pd.read_csv(paths["summary"])
    assert sorted(rows["seed"].unique()) == [0, 1] and paths["plot"].stat().st_size > 0
    np.testing.assert_allclose(rows.loc[rows["seed"] == 0, "held_out_reward"], meta["held_out_curve"]["mean_reward"],
                               rtol=1e-12)
    assert (rows["env_steps"] == rows["decisions"] * 120).all()
    expected = (rows["held_out_reward"] - rows["stock_reward"]) / (rows["yardstick_reward"] - rows["stock_reward"])
    np.testing.assert_allclose(rows["share_of_gain"], expected, rtol=1e-12)
    assert (summary["share_count"] == 2).all()
    with pytest.raises(ConfigError, match="not the asked"):    # other temperatures than the recorded ones
        curves.run_recorded(cfg, tmp_path / "agents", temps_c=[0.0], cycles=None, yardstick="heuristic",
                            out_dir=tmp_path / "out2")
