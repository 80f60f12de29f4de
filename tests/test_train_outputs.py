"""Where `python -m ev_gym_agents.train` writes (issue 23): by default a folder under the current directory,
created; a given folder whose parent is missing is an error before any training; the shipped agents' folder is
never written."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

from ev_gym_agents import train as agent_train  # noqa: E402
from ev_gym_agents.trained import TRAINED_DIR  # noqa: E402

TINY = ["--task", "preheat", "--algo", "ppo", "--timesteps", "64", "--n-envs", "8", "--no-progress"]


def _shipped_files() -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in TRAINED_DIR.iterdir()}


def test_training_writes_into_a_folder_under_the_current_directory_by_default(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shipped = _shipped_files()
    assert agent_train.main(TINY) == 0
    out = tmp_path / agent_train.DEFAULT_OUT
    assert (out / "preheat-ppo_s0.zip").is_file() and (out / "preheat-ppo_s0.json").is_file()
    assert _shipped_files() == shipped          # the package folder of the shipped agents is untouched


def test_a_given_output_folder_is_created_when_its_parent_exists(tmp_path):
    out = tmp_path / "agents_here"
    assert agent_train.main([*TINY, "--out", str(out)]) == 0
    assert (out / "preheat-ppo_s0.zip").is_file()


@pytest.mark.parametrize("extra", [[], ["--seeds", "0-1"]])
def test_a_missing_parent_of_the_given_output_folder_is_an_error_before_any_training(tmp_path, capsys, extra):
    missing = tmp_path / "no_such_parent" / "agents"
    assert agent_train.main([*TINY, *extra, "--out", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "does not exist" in err and "no_such_parent" in err
    assert not (tmp_path / "no_such_parent").exists()


def test_an_output_path_that_is_a_file_is_an_error(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("")
    assert agent_train.main([*TINY, "--out", str(afile)]) == 2
    assert "--out" in capsys.readouterr().err
