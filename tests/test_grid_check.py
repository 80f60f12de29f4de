"""`python -m ev_gym.benchmark.grid_check`: a finer DP grid beside the protocol's, cell by cell (real DP, one warm
cell: the 33-point cabin grid leaves the all optimum of us06 at 25 degC where it is, measured)."""

import pytest

from ev_gym.benchmark import grid_check


def test_the_check_prints_each_cell_and_counts_the_cells_beyond_the_tolerance(capsys):
    argv = ["--task", "all", "--cabin-points", "33", "--min-spacing-k", "0.125", "--cycles", "us06", "--temps", "25",
            "--seeds", "1", "--workers", "1"]
    assert grid_check.main(argv) == 0
    out = capsys.readouterr().out
    assert "all us06 25 degC seed 0: -21.1793 protocol, -21.1793 finer (+0.0000;" in out
    assert "0 of 1 cells move by more than 0.05 with {'cabin_points': 33, 'min_spacing_k': 0.125}" in out


def test_a_check_without_a_finer_field_is_an_error():
    with pytest.raises(SystemExit):
        grid_check.main(["--task", "all"])
