"""Output files: checked before work, all-or-none, strict JSON."""

import json

import numpy as np
import pytest

from ev_gym.outputs import OutputError, OutputSet, check_dir, check_file, strict_json


def test_check_file_rejects_a_directory_and_a_missing_parent(tmp_path):
    with pytest.raises(OutputError, match="--report .*is a directory"):
        check_file("--report", tmp_path)
    with pytest.raises(OutputError, match="parent directory .*does not exist"):
        check_file("--out", tmp_path / "no" / "such" / "file.csv")
    assert check_file("--out", tmp_path / "ok.csv") == tmp_path / "ok.csv"
    assert check_file("--out", None) is None


def test_check_dir_rejects_a_file_and_a_missing_parent(tmp_path):
    f = tmp_path / "f.txt"
    f.write_text("x")
    with pytest.raises(OutputError, match="exists and is not a directory"):
        check_dir("--out", f)
    with pytest.raises(OutputError, match="does not exist"):
        check_dir("--out", tmp_path / "a" / "b")
    assert check_dir("--out", tmp_path / "new") == tmp_path / "new"


def test_output_set_replaces_all_files_or_none(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.md"
    a.write_text("old a")
    with pytest.raises(RuntimeError):
        with OutputSet() as out:
            out.write_text(a, "new a")
            out.write_text(b, "new b")
            raise RuntimeError("interrupted")
    assert a.read_text() == "old a" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]  # no temporaries left
    with OutputSet() as out:
        out.write_text(a, "new a")
        out.write_json(b, {"x": 1})
    assert a.read_text() == "new a" and json.loads(b.read_text()) == {"x": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.md"]


def test_strict_json_writes_nan_and_inf_as_null_and_numpy_as_numbers():
    text = strict_json({"a": float("nan"), "b": [1.0, float("inf"), -float("inf")], "c": np.float64(2.5),
                        "d": np.array([1, 2]), "e": {"f": np.nan}, 3: "k"})
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"a": None, "b": [1.0, None, None], "c": 2.5, "d": [1, 2], "e": {"f": None},
                                "3": "k"}
