"""Every policy as a share of the optimum (ev_gym.benchmark.shares): hand-computed ratios and their intervals."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from ev_gym.benchmark import shares
from ev_gym.benchmark.table import t_critical

T2 = 4.302652729911275   # Student t, 2 degrees of freedom, two-sided 95 %


def _rows(values: dict[str, list[float]]) -> pd.DataFrame:
    return pd.DataFrame([{"task": "cabin", "cycle": "us06", "ambient_temp_c": -20.0, "policy": policy, "seed": seed,
                          "episode_reward": v} for policy, vs in values.items() for seed, v in enumerate(vs)])


def test_ratio_of_paired_means_with_a_delta_method_interval():
    ratio, lo, hi = shares.ratio_ci([1.0, 2.0, 3.0], [2.0, 2.0, 2.0])
    # R = 2 / 2; z = a - R b = (-1, 0, 1), sd 1; half = t(2) x 1 / (sqrt(3) x 2)
    assert t_critical(3) == pytest.approx(T2)
    assert ratio == 1.0
    assert (lo, hi) == pytest.approx((1.0 - T2 / (2 * math.sqrt(3)), 1.0 + T2 / (2 * math.sqrt(3))))


def test_a_ratio_over_no_gain_is_undefined():
    assert math.isnan(shares.ratio_ci([1.0, 2.0], [0.004, 0.006])[0])     # mean 0.005 < MIN_GAIN
    assert math.isnan(shares.ratio_ci([1.0, 2.0], [-3.0, -1.0])[0])       # the optimum below the reference
    ratio, lo, hi = shares.ratio_ci([1.0], [2.0])
    assert ratio == 0.5 and math.isnan(lo) and math.isnan(hi)             # one seed: no interval


def test_share_and_position_of_a_policy_by_hand():
    rows = _rows({"baseline": [0.0, 0.0, 0.0], "tuned-heuristic": [5.0, 5.0, 5.0], "dp-optimum": [10.0, 10.0, 10.0],
                  "agent": [7.0, 8.0, 9.0]})
    table = shares.reference_table(rows, baseline="baseline", heuristic="tuned-heuristic", optimum="dp-optimum")
    agent = table.set_index("policy").loc["agent"]
    # share = mean(agent - stock) / mean(optimum - stock) = 8 / 10; z = (7, 8, 9) - 0.8 x 10 = (-1, 0, 1)
    assert agent["share"] == pytest.approx(0.8)
    assert agent["share_ci_hi"] - agent["share"] == pytest.approx(T2 / (math.sqrt(3) * 10))
    # position = mean(agent - heuristic) / mean(optimum - heuristic) = 3 / 5; z = (2, 3, 4) - 0.6 x 5 = (-1, 0, 1)
    assert agent["position"] == pytest.approx(0.6)
    assert agent["position_ci_lo"] == pytest.approx(0.6 - T2 / (math.sqrt(3) * 5))
    # optimum - agent = (3, 2, 1): mean 2, sd 1
    assert agent["optimum_minus_policy"] == pytest.approx(2.0)
    assert agent["optimum_minus_policy_ci_hi"] == pytest.approx(2.0 + T2 / math.sqrt(3))
    heuristic = table.set_index("policy").loc["tuned-heuristic"]
    assert heuristic["share"] == pytest.approx(0.5) and heuristic["position"] == pytest.approx(0.0)
    stock = table.set_index("policy").loc["baseline"]
    assert stock["share"] == 0.0 and stock["position"] == pytest.approx(-1.0)
    assert "dp-optimum" not in set(table["policy"])


def test_the_markdown_and_headline_carry_every_policy():
    rows = _rows({"baseline": [0.0, 0.0], "tuned-heuristic": [5.0, 5.0], "dp-optimum": [10.0, 10.0],
                  "mpc": [6.0, 7.0]})
    table = shares.reference_table(rows, baseline="baseline", heuristic="tuned-heuristic", optimum="dp-optimum")
    md = shares.reference_markdown(table)
    assert "| cabin | us06 | -20 | mpc | 2 | 0.65 [" in md
    head = shares.headline_table(table).set_index("policy")
    assert head.loc["mpc", "share_median"] == pytest.approx(0.65)
    assert head.loc["mpc", "worst_optimum_minus_policy"] == pytest.approx(3.5)


def test_the_claim_is_checked_per_episode_against_the_tolerance():
    rows = _rows({"baseline": [0.0, 0.0], "dp-optimum": [10.0, 10.0], "agent": [9.0, 10.08], "mpc": [10.04, 2.0]})
    above = shares.above_optimum(rows, optimum="dp-optimum")
    # agent seed 1: 10.08 - 10 (the largest), mpc seed 0: 10.04 - 10, then the rest
    assert list(zip(above["policy"], above["seed"], strict=True))[:2] == [("agent", 1), ("mpc", 0)]
    assert above["above"].tolist()[:2] == pytest.approx([0.08, 0.04])
    assert "FAILS on 1 of 6 policy episodes" in shares.claim_markdown(rows, optimum="dp-optimum", tolerance=0.05)
    assert "holds on all 6" in shares.claim_markdown(rows, optimum="dp-optimum", tolerance=0.1)
