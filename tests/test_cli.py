"""The command line runs what users run: simulate and replicate end to end."""

import json

import pandas as pd
import pytest

from ev_gym.cli import main


def test_simulate_command_writes_trace_and_plot(tmp_path, capsys):
    out, fig = tmp_path / "trace.csv", tmp_path / "fig.png"
    assert main(["simulate", "--cycle", "udds", "--temp", "-20", "--out", str(out), "--plot", str(fig)]) == 0
    text = capsys.readouterr().out
    assert "Wh/km" in text and "energy balance residual" in text
    trace = pd.read_csv(out)
    assert {"time_s", "speed_mps", "battery_current_a", "soc", "limiter_state"} <= set(trace.columns)
    assert len(trace) == 1369
    assert fig.stat().st_size > 10_000


def test_simulate_command_json_and_bad_input_exit_code(capsys):
    assert main(["simulate", "--cycle", "us06", "--temp", "0", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["cycle"] == "us06" and summary["wh_per_km"] > 100
    assert main(["simulate", "--cycle", "udds", "--temp", "-60"]) == 2
    assert "outside the battery table" in capsys.readouterr().err


def test_replicate_prints_study_and_model_side_by_side(tmp_path, capsys):
    assert main(["replicate", "--out", str(tmp_path), "--no-figures"]) == 0
    text = capsys.readouterr().out
    for needle in ("| udds | 116 |", "| hwfet | 144 |", "| us06 | 205 |", "mean R_int", "final SOC from 70 %",
                   "stock pack 96s1p", "study pack 96s2p"):
        assert needle in text
    data = json.loads((tmp_path / "replicate.json").read_text())
    cold, warm = data["study_96s2p"]["udds@-20"], data["study_96s2p"]["udds@25"]
    # the cold costs energy and resistance rises several-fold, as in the study
    assert cold["wh_per_km"] > warm["wh_per_km"]
    assert cold["mean_r_int_ohm"] > 4 * warm["mean_r_int_ohm"]


@pytest.mark.parametrize("argv", [["simulate", "--cycle", "nonexistent"], ["simulate", "--soc", "1.5"]])
def test_cli_errors_are_reported_not_raised(argv, capsys):
    assert main(argv) == 2
    assert "error" in capsys.readouterr().err


def test_available_model_configs_are_the_models_not_the_benchmark_protocol():
    from ev_gym.config import available, load_config

    names = available()
    assert {"i3_stock", "i3_tum", "study_96s2p"} <= set(names) and "benchmark" not in names
    for name in names:
        assert load_config(name).name  # every listed name loads as a model
