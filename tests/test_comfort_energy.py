"""The cabin tasks' comfort-energy front (ev_gym/benchmark/table.py comfort_energy_table, figures.py
plot_comfort_energy) on hand-made episode rows."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from ev_gym.benchmark.figures import plot_comfort_energy
from ev_gym.benchmark.table import comfort_energy_markdown, comfort_energy_table


def _rows() -> pd.DataFrame:
    cell = {"task": "cabin", "cycle": "us06", "ambient_temp_c": -20.0}
    # (policy, seed, battery Wh/km, grid Wh, comfort K s): seed means A (100, 50), B (90, 80), C (110, 60)
    data = [("A", 0, 98.0, 10.0, 40.0), ("A", 1, 102.0, 12.0, 60.0), ("B", 0, 90.0, 0.0, 80.0),
            ("B", 1, 90.0, 0.0, 80.0), ("C", 0, 110.0, 5.0, 60.0), ("C", 1, 110.0, 5.0, 60.0)]
    rows = [{**cell, "policy": p, "seed": s, "battery_wh_per_km": wh, "grid_energy_wh": g, "comfort_ks": ks}
            for p, s, wh, g, ks in data]
    rows.append({"task": "preheat", "cycle": "us06", "ambient_temp_c": -20.0, "policy": "A", "seed": 0,
                 "battery_wh_per_km": 120.0, "grid_energy_wh": 0.0, "comfort_ks": math.nan})
    return pd.DataFrame(rows)


def test_the_front_keeps_the_policies_no_other_beats_in_both_energy_and_comfort():
    front = comfort_energy_table(_rows()).set_index("policy")
    assert set(front["task"]) == {"cabin"}                     # the task without a cabin is left out
    assert front.loc["A", "battery_wh_per_km"] == 100.0 and front.loc["A", "comfort_ks"] == 50.0
    assert front.loc["A", "grid_energy_wh"] == 11.0 and front.loc["A", "n_seeds"] == 2
    # C uses more energy than A at worse comfort: dominated; A (comfort) and B (energy) trade one for the other
    assert front["on_front"].to_dict() == {"A": True, "B": True, "C": False}
    lines = comfort_energy_markdown(front.reset_index()).splitlines()
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines if line.startswith("| cabin")]
    assert ["cabin", "us06", "-20", "C", "2", "110", "5", "60", "no"] in cells


def test_equal_points_do_not_dominate_each_other_and_the_figure_is_written(tmp_path):
    rows = _rows()
    rows.loc[rows["policy"] == "C", ["battery_wh_per_km", "comfort_ks"]] = [100.0, 50.0]   # C = A's seed means
    front = comfort_energy_table(rows).set_index("policy")
    assert front["on_front"].to_dict() == {"A": True, "B": True, "C": True}
    path = plot_comfort_energy(rows, tmp_path / "front.png", task="cabin")
    assert path.stat().st_size > 0


def test_issue_22_targets_count_the_cold_cells_the_gap_closed_and_the_warm_cells_worse():
    from ev_gym.benchmark.table import target_table

    rows = []
    # (cycle, temp): (heuristic, bound, learned) per seed 0..2
    cells = {("us06", -20.0): ([-10.0, -11.0, -12.0], [-6.0, -7.0, -8.0], [-8.0, -9.0, -10.0]),   # half the gap
             ("us06", 0.0): ([-5.0, -5.0, -5.0], [-5.0, -5.0, -5.0], [-5.1, -5.1, -5.1]),          # no headroom
             ("udds", -20.0): ([-9.0, -9.0, -9.0], [-8.0, -8.5, -8.0], [-9.5, -9.6, -9.4]),        # below by 0.5
             ("us06", 25.0): ([-3.0, -3.1, -3.2], [-3.0, -3.1, -3.2], [-3.5, -3.7, -3.6])}         # worse, CI < 0
    for (cycle, temp), by_policy in cells.items():
        for policy, values in zip(("tuned-heuristic", "dp-optimum", "agent"), by_policy, strict=True):
            rows += [{"task": "all", "policy": policy, "cycle": cycle, "ambient_temp_c": temp, "seed": s,
                      "episode_reward": r} for s, r in enumerate(values)]
    out = target_table(pd.DataFrame(rows), learned="agent")
    assert (out["cold_cells"], out["cold_at_heuristic"]) == (3, 2)      # udds -20 misses by 0.5 > 0.2
    # headroom CI excludes 0 at us06 -20 (4, 4, 4) and udds -20 (1, 0.5, 1); us06 0 has none
    assert out["closed"] == [0.5, pytest.approx(-0.5 / (2.5 / 3))]
    assert out["gap_closed_median"] == pytest.approx((0.5 - 0.6) / 2)
    assert (out["warm_cells"], out["warm_worse"]) == (1, 1)


def test_the_targets_frame_has_a_line_per_learned_policy_and_says_whether_it_meets_them():
    from ev_gym.benchmark.table import targets_frame

    rows = []
    # one cold cell at the optimum (meets) for "good", below the heuristic by 1 for "bad"; task regen_blend
    for policy, values in (("tuned-heuristic", [-10.0, -11.0, -12.0]), ("dp-optimum", [-6.0, -7.0, -8.5]),
                           ("good", [-6.0, -7.0, -8.5]), ("bad", [-11.0, -12.0, -13.0])):
        rows += [{"task": "regen_blend", "policy": policy, "cycle": "us06", "ambient_temp_c": -20.0, "seed": s,
                  "episode_reward": r} for s, r in enumerate(values)]
    rows += [{"task": "cabin", "policy": "orphan", "cycle": "us06", "ambient_temp_c": -20.0, "seed": 0,
              "episode_reward": -1.0}]   # its task has no heuristic or optimum rows: left out
    frame = targets_frame(pd.DataFrame(rows), ["bad", "good", "orphan"]).set_index("policy")
    assert list(frame.index) == ["bad", "good"]
    assert frame.loc["good", "cold_cells_at_heuristic"] == "1 of 1" and frame.loc["good", "meets_targets"]
    assert frame.loc["good", "gap_closed_median"] == 1.0
    assert frame.loc["bad", "cold_cells_at_heuristic"] == "0 of 1" and not frame.loc["bad", "meets_targets"]
    assert frame.loc["bad", "gap_closed_median"] == pytest.approx(-1.0 / (11.0 - 7.1667), rel=1e-3)
