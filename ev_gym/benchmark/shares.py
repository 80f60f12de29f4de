"""Every policy as a share of the optimum: the field's way of reporting ("reaches 95 % of the DP optimum").

Per (task, cycle, temperature) and policy, from the episode rows (paired by seed):

* share of the optimum's gain over stock: mean(policy - stock) / mean(optimum - stock);
* position between the tuned heuristic and the optimum: mean(policy - heuristic) / mean(optimum - heuristic)
  (0 = the heuristic, 1 = the optimum, < 0 below the heuristic);
* optimum minus policy, mean [95 % CI].

The claim that no policy beats the optimum is checked per episode (`above_optimum`, `claim_markdown`): no
policy's episode reward above the optimum's on the same episode by more than the DP's stated tolerance
(`optimum.TOLERANCE_REWARD`).

The CIs of the ratios are delta-method Student-t intervals over seeds: for R = mean(a) / mean(b) with paired
samples a_i, b_i, z_i = a_i - R b_i and half-width t(n-1) sd(z) / (sqrt(n) |mean(b)|). A ratio is undefined
(nan) when its denominator's mean is below `MIN_GAIN` reward: the optimum gains nothing to share out.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ev_gym.benchmark.table import paired_interval, t_critical

MIN_GAIN = 0.01   # reward per episode: below it the optimum's gain is not worth a ratio
CELL = ["task", "cycle", "ambient_temp_c"]


def ratio_ci(a, b, *, min_den: float = MIN_GAIN) -> tuple[float, float, float]:
    """(mean(a) / mean(b), CI low, CI high) of paired samples; nan when mean(b) < min_den, CI nan for n < 2."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    mb = float(b.mean())
    if not mb >= min_den:
        return float("nan"), float("nan"), float("nan")
    ratio = float(a.mean()) / mb
    n = a.size
    if n < 2:
        return ratio, float("nan"), float("nan")
    half = t_critical(n) * float((a - ratio * b).std(ddof=1)) / (math.sqrt(n) * abs(mb))
    return ratio, ratio - half, ratio + half


def reference_table(rows: pd.DataFrame, *, baseline: str, heuristic: str, optimum: str,
                    metric: str = "episode_reward") -> pd.DataFrame:
    """Share, position and optimum-minus-policy per cell and policy (module docstring); one row per policy
    other than the optimum that has episodes on every seed the optimum has."""
    records = []
    for (task, cycle, temp), cell in rows.groupby(CELL, sort=False):
        by = cell.pivot_table(index="seed", columns="policy", values=metric, aggfunc="first")
        if optimum not in by or baseline not in by:
            continue
        o, b = by[optimum], by[baseline]
        h = by[heuristic] if heuristic in by else None
        for policy in by.columns:
            if policy == optimum or by[policy].isna().any():
                continue
            v = by[policy]
            share = ratio_ci(v - b, o - b)
            position = ratio_ci(v - h, o - h) if h is not None else (float("nan"),) * 3
            gap = paired_interval(o - v)
            records.append({"task": task, "cycle": cycle, "ambient_temp_c": temp, "policy": policy,
                            "n_seeds": int(v.size), f"policy_{metric}": float(v.mean()),
                            f"optimum_{metric}": float(o.mean()), "share": share[0], "share_ci_lo": share[1],
                            "share_ci_hi": share[2], "position": position[0], "position_ci_lo": position[1],
                            "position_ci_hi": position[2], "optimum_minus_policy": gap[0],
                            "optimum_minus_policy_ci_lo": gap[1], "optimum_minus_policy_ci_hi": gap[2]})
    return pd.DataFrame.from_records(records)


def _interval(r, name: str) -> str:
    value, lo, hi = r[name], r[f"{name}_ci_lo"], r[f"{name}_ci_hi"]
    if math.isnan(value):
        return "n/a"
    return f"{value:.2f} [{lo:.2f}, {hi:.2f}]" if math.isfinite(lo) else f"{value:.2f}"


def reference_markdown(table: pd.DataFrame) -> str:
    """Markdown of `reference_table`."""
    head = ["task", "cycle", "T (degC)", "policy", "n", "share of the optimum's gain over stock [95 % CI]",
            "position (0 = tuned heuristic, 1 = optimum) [95 % CI]", "optimum - policy (reward) [95 % CI]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in table.iterrows():
        lines.append(f"| {r['task']} | {r['cycle']} | {r['ambient_temp_c']:g} | {r['policy']} | {r['n_seeds']} | "
                     f"{_interval(r, 'share')} | {_interval(r, 'position')} | {_interval(r, 'optimum_minus_policy')} |")
    return "\n".join(lines)


def headline_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per task and policy over the cells: median / min / max share of the optimum's gain, median position,
    and the largest optimum - policy gap's lower CI end (negative = a policy above the optimum)."""
    if table.empty:
        return pd.DataFrame()
    g = table.groupby(["task", "policy"], sort=True)
    return pd.DataFrame({
        "cells": g.size(), "share_median": g["share"].median(), "share_min": g["share"].min(),
        "share_max": g["share"].max(), "position_median": g["position"].median(),
        "worst_optimum_minus_policy": g["optimum_minus_policy"].min()}).reset_index()


EPISODE = ["task", "cycle", "ambient_temp_c", "seed"]


def above_optimum(rows: pd.DataFrame, *, optimum: str, metric: str = "episode_reward") -> pd.DataFrame:
    """Every episode of a policy other than `optimum` with `above` = its reward minus the optimum's on the same
    episode (nan where the optimum did not run), largest first."""
    best = rows[rows["policy"] == optimum].set_index(EPISODE)[metric]
    others = rows[rows["policy"] != optimum]
    above = others[metric].to_numpy() - best.reindex(pd.MultiIndex.from_frame(others[EPISODE])).to_numpy()
    return others[[*EPISODE, "policy", metric]].assign(above=above).sort_values("above", ascending=False)


def claim_markdown(rows: pd.DataFrame, *, optimum: str, tolerance: float) -> str:
    """One paragraph: whether any policy scores above the optimum by more than `tolerance` on an episode, and
    the closest episodes."""
    above = above_optimum(rows, optimum=optimum)
    if above.empty or above["above"].isna().all():
        return "No episode to check against the optimum."
    failed = above[above["above"] > tolerance]
    verdict = (f"FAILS on {len(failed)} of {len(above)} policy episodes" if len(failed) else
               f"holds on all {len(above)} policy episodes")
    return (f"Claim: no policy scores above the DP optimum of the same episode by more than {tolerance:g} reward "
            f"(the DP's stated tolerance): {verdict}. Closest episodes (policy minus optimum):\n\n"
            + above.head(5).round(4).to_markdown(index=False))
