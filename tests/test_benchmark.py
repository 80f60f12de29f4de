"""Benchmark: tables and CI arithmetic, references, and a tiny grid end to end (table with every column)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from ev_gym.benchmark import table
from ev_gym.benchmark.loop import METRICS, make_env, run_episode
from ev_gym.benchmark.references import OpenLoopSchedule, open_loop_candidates, tuned_heuristic
from ev_gym.benchmark.run import Job, run_benchmark, run_job, task_env_kwargs
from ev_gym.cli import main as cli_main


def _rows(policy_values: dict[str, list[float]]) -> pd.DataFrame:
    records = []
    for policy, values in policy_values.items():
        for seed, v in enumerate(values):
            record = {"task": "preheat", "cycle": "us06", "ambient_temp_c": -20.0, "policy": policy, "seed": seed}
            record.update({m: v for m in table.TABLE_METRICS})
            records.append(record)
    return pd.DataFrame(records)


def test_summary_mean_std_over_seeds():
    summary = table.summary_table(_rows({"baseline": [1.0, 2.0, 3.0]}))
    row = summary.iloc[0]
    assert row["n_seeds"] == 3 and row["battery_wh_per_km_mean"] == 2.0 and row["battery_wh_per_km_std"] == 1.0


def test_paired_difference_and_confidence_interval():
    rows = _rows({"baseline": [10.0, 20.0, 30.0], "learned": [9.0, 18.8, 28.9]})
    diff = table.diff_table(rows).iloc[0]
    d = np.array([-1.0, -1.2, -1.1])
    half = table.t_critical(3) * d.std(ddof=1) / math.sqrt(3)
    assert diff["battery_wh_per_km_diff"] == pytest.approx(d.mean())
    assert diff["battery_wh_per_km_ci_lo"] == pytest.approx(d.mean() - half)
    assert diff["battery_wh_per_km_ci_hi"] == pytest.approx(d.mean() + half)
    assert diff["battery_wh_per_km_verdict"] == "better"      # lower Wh/km, CI below 0
    assert diff["estimated_range_km_verdict"] == "worse"      # lower range, CI below 0
    assert table.t_critical(3) == pytest.approx(4.302653, rel=1e-5)


def test_verdicts():
    assert table.verdict("battery_wh_per_km", -2.0, 1.0) == "n.s."
    assert table.verdict("episode_reward", 0.5, 1.0) == "better"
    assert table.verdict("plating_metric_as", 0.5, 1.0) == "worse"
    assert table.verdict("grid_energy_wh", 0.5, 1.0) == "differs"
    assert table.verdict("episode_reward", float("nan"), float("nan")).startswith("n/a")


def test_position_between_heuristic_and_bound():
    rows = _rows({"baseline": [0.0, 0.0], "tuned-heuristic": [1.0, 1.0], "open-loop-bound": [3.0, 3.0],
                  "agent": [2.0, 2.0]})
    pos = table.position_table(rows, learned=["agent"], heuristic="tuned-heuristic", bound="open-loop-bound")
    assert pos.iloc[0]["position"] == pytest.approx(0.5)


def test_open_loop_grid_contains_the_stock_controls():
    preheat = {(c.plugged_action, c.drive_action) for c in open_loop_candidates("preheat")}
    assert ((-1.0,), (-1.0,)) in preheat                       # heater off = stock
    regen = {c.drive_action for c in open_loop_candidates("regen_blend")}
    assert (1.0,) in regen                                     # full regen = stock


def test_bound_is_at_least_the_baseline():
    kw = task_env_kwargs("regen_blend")
    base, _ = run_job(Job("regen_blend", "baseline", "cadc_urban", -10.0, 0, kw))
    bound, _ = run_job(Job("regen_blend", "open-loop-bound", "cadc_urban", -10.0, 0, kw))
    assert bound["episode_reward"] >= base["episode_reward"] - 1e-9
    assert "bound_choice" in bound


def test_heuristics_and_schedules_run_through_the_loop():
    for task in ("preheat", "regen_blend"):
        env = make_env({**task_env_kwargs(task), "cycle": "us06", "ambient_temp_c": -20.0,
                        "preconditioning_s": 60.0 if task == "preheat" else 0.0})
        for policy in (tuned_heuristic(task, {}), OpenLoopSchedule((0.0,), (-1.0,))):
            metrics, trace = run_episode(policy, env, seed=3, trace=True)
            assert set(METRICS) <= set(metrics) and len(trace) > 500
            assert {"soc", "battery_temp_c"} <= set(trace[0])


def test_tiny_grid_produces_every_column(tmp_path):
    result = run_benchmark(policies=["baseline", "thermostat", "tuned-heuristic", "open-loop-bound"],
                           tasks=["preheat"], cycles=["cadc_urban"], temps=[-20.0], seeds=2, out=tmp_path,
                           workers=2, progress=False)
    for metric in table.TABLE_METRICS:
        assert f"{metric}_mean" in result.summary and f"{metric}_std" in result.summary
        assert table.LABELS[metric] in result.markdown
    assert set(result.summary["policy"]) == {"baseline", "thermostat", "tuned-heuristic", "open-loop-bound"}
    for metric in table.DIFF_METRICS:
        for suffix in ("diff", "ci_lo", "ci_hi", "verdict"):
            assert f"{metric}_{suffix}" in result.diff
    for name in ("rows.csv", "summary.csv", "diff.csv", "report.md", "benchmark_energy_preheat.png",
                 "benchmark_traces_preheat.png"):
        assert (tmp_path / name).exists(), name
    assert (result.rows.groupby("policy").size() == 2).all()


def test_cli_parses_negative_temperature_lists(tmp_path, capsys):
    rc = cli_main(["benchmark", "--policies", "baseline,open-loop-bound", "--tasks", "regen_blend", "--cycles",
                   "cadc_urban", "--temps", "-20,-10", "--seeds", "1", "--workers", "1", "--out", str(tmp_path),
                   "--no-plots", "--no-progress"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "Policy minus baseline" in out and "open-loop-bound" in out
    summary = pd.read_csv(tmp_path / "summary.csv")
    assert sorted(summary["ambient_temp_c"].unique()) == [-20.0, -10.0]
    equal = pd.read_csv(tmp_path / "equal_energy.csv")  # stock = the blend-1 point of the curve: no difference
    assert (equal["policy"] == "baseline").all()
    np.testing.assert_allclose(equal["plating_vs_blend_diff"], 0.0, atol=1e-6)


def check_interrupted_run(out, result) -> None:
    """Ctrl-C: exit 130 within seconds, one line and no traceback, the finished episodes written and marked
    partial (run.json, report.md), every file whole (no temporaries left), no worker process left."""
    import json

    assert result["rc"] == 130, result["text"][-2000:]
    assert result["stop_s"] < 15.0
    assert "Traceback" not in result["text"]
    lines = [line for line in result["text"].splitlines() if "interrupted" in line]
    assert len(lines) == 1 and "marked partial" in lines[0], lines
    status = json.loads((out / "run.json").read_text())
    rows = pd.read_csv(out / "rows.csv")
    assert status["partial"] is True and status["episodes_total"] == 40
    assert 3 <= status["episodes_finished"] == len(rows) < 40
    assert len(status["missing"]) == 40 - len(rows)
    assert rows[table.TABLE_METRICS[0]].notna().all()
    assert (out / "report.md").read_text().startswith("PARTIAL: interrupted after")
    assert not [p.name for p in out.iterdir() if ".tmp" in p.name]
    assert not result["left"], f"worker processes left: {result['left']}"


def test_ctrl_c_keeps_the_finished_episodes_local_backend(tmp_path):
    from cli_process import interrupt_benchmark

    check_interrupted_run(tmp_path, interrupt_benchmark(tmp_path, []))

