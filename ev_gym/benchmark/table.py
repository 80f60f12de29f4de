"""Benchmark tables: mean +/- std over seeds per (task, cycle, temperature, policy), and each policy minus
the baseline with a paired 95 % confidence interval and a plain-words verdict.

Rows in: one per episode, columns `task, policy, cycle, ambient_temp_c, seed` + metrics (episodes.METRICS,
`episode_reward`). Pairing: policy and baseline episodes with the same env seed (same reset seed, hence the
same initial state); for learned policies seed i is also the i-th training seed.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd

from ev_gym.benchmark.episodes import METRICS

KEYS = ["task", "cycle", "ambient_temp_c", "policy"]
TABLE_METRICS = (*METRICS, "episode_reward")
# +1: larger is better, -1: smaller is better, 0: no preferred direction
DIRECTION = {"battery_wh_per_km": -1, "grid_energy_wh": 0, "total_energy_wh": -1, "plating_metric_as": -1,
             "final_soc": 1, "estimated_range_km": 1, "missed_trace_steps": -1, "episode_reward": 1,
             "comfort_ks": -1}
LABELS = {"battery_wh_per_km": "battery Wh/km", "grid_energy_wh": "grid Wh", "total_energy_wh": "total Wh",
          "plating_metric_as": "plating A*s", "final_soc": "final SOC", "estimated_range_km": "range km",
          "missed_trace_steps": "missed steps", "episode_reward": "reward", "comfort_ks": "comfort K*s"}
DIFF_METRICS = ("battery_wh_per_km", "total_energy_wh", "plating_metric_as", "estimated_range_km",
                "missed_trace_steps", "episode_reward")
# the cabin tasks' table: battery Wh/km, grid Wh, comfort, plating, range (paired CIs against the baseline)
CABIN_DIFF_METRICS = ("battery_wh_per_km", "grid_energy_wh", "comfort_ks", "plating_metric_as", "estimated_range_km",
                      "episode_reward")
CONFIDENCE = 0.95
BASELINE = "baseline"


def summary_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Mean and std (ddof=1; 0 for one seed) over seeds: columns `<metric>_mean`, `<metric>_std`, `n_seeds`."""
    grouped = rows.groupby(KEYS, sort=False)
    out = grouped[list(TABLE_METRICS)].agg(["mean", "std"])
    out.columns = [f"{m}_{s}" for m, s in out.columns]
    out = out.fillna({c: 0.0 for c in out.columns if c.endswith("_std")})
    out.insert(0, "n_seeds", grouped.size())
    return out.reset_index()


def t_critical(n: int, confidence: float = CONFIDENCE) -> float:
    """Two-sided Student-t critical value for n paired samples (nan for n < 2)."""
    if n < 2:
        return float("nan")
    from scipy.stats import t

    return float(t.ppf(0.5 + confidence / 2.0, n - 1))


def paired_interval(d, confidence: float = CONFIDENCE) -> tuple[float, float, float]:
    """(mean, low, high) of paired differences `d`: the Student-t interval of the mean (scipy.stats); the bounds
    are nan for fewer than 2 pairs."""
    from scipy import stats

    d = np.asarray(d, dtype=float)
    mean = float(d.mean())
    if d.size < 2:
        return mean, float("nan"), float("nan")
    sem = float(stats.sem(d))
    if sem == 0.0:   # identical differences: the interval is the point (scipy returns nan for scale 0)
        return mean, mean, mean
    lo, hi = stats.t.interval(confidence, d.size - 1, loc=mean, scale=sem)
    return mean, float(lo), float(hi)


def markdown(head: list[str], rows: list[list], caption: str = "") -> str:
    """A Markdown table of preformatted cells (`pandas.DataFrame.to_markdown`, strings kept as given)."""
    text = pd.DataFrame(rows, columns=head).to_markdown(index=False, disable_numparse=True)
    return f"{caption}\n\n{text}" if caption else text


def verdict(metric: str, lo: float, hi: float) -> str:
    """'better' / 'worse' when the CI excludes 0, 'n.s.' otherwise, 'differs' for direction-free metrics."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "n/a (1 seed)"
    if lo <= 0.0 <= hi:
        return "n.s."
    sign = DIRECTION.get(metric, 0)
    if sign == 0:
        return "differs"
    return "better" if (lo > 0) == (sign > 0) else "worse"


def diff_table(rows: pd.DataFrame, *, baseline: str = BASELINE, metrics=DIFF_METRICS) -> pd.DataFrame:
    """Policy minus baseline, paired by seed: mean difference, CI bounds and verdict per metric."""
    base = rows[rows["policy"] == baseline].set_index(["task", "cycle", "ambient_temp_c", "seed"])
    records = []
    for (task, cycle, temp, policy), group in rows.groupby(KEYS, sort=False):
        if policy == baseline:
            continue
        record = {"task": task, "cycle": cycle, "ambient_temp_c": temp, "policy": policy}
        idx = [(task, cycle, temp, s) for s in group["seed"]]
        present = [i in base.index for i in idx]
        if not all(present):
            continue
        n = len(idx)
        record["n_seeds"] = n
        for metric in metrics:
            mean, lo, hi = paired_interval(group[metric].to_numpy(float) - base.loc[idx, metric].to_numpy(float))
            record[f"{metric}_diff"], record[f"{metric}_ci_lo"], record[f"{metric}_ci_hi"] = mean, lo, hi
            record[f"{metric}_verdict"] = verdict(metric, lo, hi)
        records.append(record)
    return pd.DataFrame.from_records(records)


def position_table(rows: pd.DataFrame, *, learned: list[str], heuristic: str, bound: str,
                   baseline: str = BASELINE, metric: str = "episode_reward") -> pd.DataFrame:
    """Where each learned policy sits: (learned - heuristic) / (bound - heuristic) of the seed-mean `metric`.

    0 = as good as the tuned heuristic, 1 = reaches the bound (the benchmark passes the DP optimum), < 0 = worse
    than the heuristic. `gap` = bound - heuristic; when gap < max(0.5 % of |heuristic|, 0.01) the position is
    undefined (nan): the heuristic already is at the bound, and a ratio over a negative gap would rank a policy
    worse than the heuristic as "beyond the bound". `shares.reference_table` gives every policy's position with a
    paired CI.
    """
    means = rows.groupby(KEYS, sort=False)[metric].mean()
    records = []
    for (task, cycle, temp), _ in rows.groupby(["task", "cycle", "ambient_temp_c"], sort=False):
        def get(policy, _k=(task, cycle, temp)):
            return float(means.get((*_k, policy), float("nan")))

        h, b, base = get(heuristic), get(bound), get(baseline)
        for name in learned:
            v = get(name)
            if math.isnan(v):
                continue
            gap = b - h
            pos = (v - h) / gap if gap >= max(0.005 * abs(h), 0.01) else float("nan")
            records.append({"task": task, "cycle": cycle, "ambient_temp_c": temp, "policy": name,
                            f"baseline_{metric}": base, f"heuristic_{metric}": h, f"learned_{metric}": v,
                            f"bound_{metric}": b, "gap": gap, "position": pos})
    return pd.DataFrame.from_records(records)


def equal_energy_table(rows: pd.DataFrame, *, bound: str = "dp-optimum") -> pd.DataFrame:
    """Regen: plating of each policy minus that of the constant blend with the same battery energy.

    The constant-blend curve (battery Wh, plating A s) of each episode comes from the bound rows
    (`blend_curve`); linear interpolation in energy, edge values held. Mean and paired 95 % CI over seeds.
    """
    if "blend_curve" not in rows:
        return pd.DataFrame()
    curves = rows[(rows["policy"] == bound) & rows["blend_curve"].notna()].set_index(
        ["task", "cycle", "ambient_temp_c", "seed"])["blend_curve"]
    records = []
    for (task, cycle, temp, policy), group in rows.groupby(KEYS, sort=False):
        if policy == bound or task not in {k[0] for k in curves.index}:
            continue
        d = []
        for _, r in group.iterrows():
            key = (task, cycle, temp, r["seed"])
            if key not in curves.index:
                break
            curve = np.array(json.loads(curves.loc[key]), dtype=float)
            curve = curve[np.argsort(curve[:, 0])]
            d.append(r["plating_metric_as"] - float(np.interp(r["battery_energy_wh"], curve[:, 0], curve[:, 1])))
        else:
            mean, lo, hi = paired_interval(d)
            records.append({"task": task, "cycle": cycle, "ambient_temp_c": temp, "policy": policy, "n_seeds": len(d),
                            "plating_vs_blend_diff": mean, "ci_lo": lo, "ci_hi": hi,
                            "verdict": verdict("plating_metric_as", lo, hi)})
    return pd.DataFrame.from_records(records)


def equal_energy_markdown(equal: pd.DataFrame) -> str:
    head = ["cycle", "T (degC)", "policy", "n", "Δ plating A*s vs constant blend at equal energy [95 % CI]"]
    return markdown(head, [[r["cycle"], f"{r['ambient_temp_c']:g}", r["policy"], str(int(r["n_seeds"])),
                            f"{_fmt(r['plating_vs_blend_diff'], 3)} [{_fmt(r['ci_lo'], 3)}, {_fmt(r['ci_hi'], 3)}] "
                            f"{r['verdict']}"] for _, r in equal.iterrows()])


def _cell_keys(r) -> list[str]:
    """The (task, cycle, temperature, policy) cells of a table row."""
    return [r["task"], r["cycle"], f"{r['ambient_temp_c']:g}", r["policy"]]


def _fmt(value: float, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "nan"
    return f"{value:.{digits}g}"


def summary_markdown(summary: pd.DataFrame) -> str:
    """Markdown of `summary_table`: one row per (task, cycle, temp, policy), metrics as mean +/- std."""
    head = ["task", "cycle", "T (degC)", "policy", "n"] + [LABELS[m] for m in TABLE_METRICS]
    return markdown(head, [[*_cell_keys(r), str(int(r["n_seeds"])),
                            *(f"{_fmt(r[f'{m}_mean'])} ± {_fmt(r[f'{m}_std'], 2)}" for m in TABLE_METRICS)]
                           for _, r in summary.iterrows()])


def diff_markdown(diff: pd.DataFrame, metrics=DIFF_METRICS) -> str:
    """Markdown of `diff_table`: mean difference [95 % CI] and verdict per metric."""
    head = ["task", "cycle", "T (degC)", "policy - baseline", "n"] + [f"Δ {LABELS[m]}" for m in metrics]
    return markdown(head, [[*_cell_keys(r), str(int(r["n_seeds"])),
                            *(f"{_fmt(r[f'{m}_diff'], 3)} [{_fmt(r[f'{m}_ci_lo'], 3)}, {_fmt(r[f'{m}_ci_hi'], 3)}] "
                              f"{r[f'{m}_verdict']}" for m in metrics)] for _, r in diff.iterrows()])


def position_markdown(position: pd.DataFrame, metric: str = "episode_reward") -> str:
    """Markdown of `position_table`."""
    head = ["task", "cycle", "T (degC)", "policy", "baseline", "tuned heuristic", "learned", "bound (DP optimum)",
            "position (0 = heuristic, 1 = bound)"]
    return markdown(head, [[*_cell_keys(r), _fmt(r[f"baseline_{metric}"]), _fmt(r[f"heuristic_{metric}"]),
                            _fmt(r[f"learned_{metric}"]), _fmt(r[f"bound_{metric}"]),
                            "n/a: heuristic at or above the bound" if math.isnan(r["position"])
                            else _fmt(r["position"], 3)] for _, r in position.iterrows()],
                    caption=f"Seed-mean {LABELS.get(metric, metric)}.")


def significance_counts(diff: pd.DataFrame, metric: str = "episode_reward") -> pd.DataFrame:
    """How many (cycle, temperature) cells each policy is better / n.s. / worse than the baseline in."""
    col = f"{metric}_verdict"
    if diff.empty or col not in diff:
        return pd.DataFrame()
    counts = diff.groupby(["task", "policy"])[col].value_counts().unstack(fill_value=0)
    return counts.reindex(columns=sorted(counts.columns)).reset_index()


def headroom_table(rows: pd.DataFrame, *, heuristic: str = "tuned-heuristic", bound: str = "dp-optimum",
                   metric: str = "episode_reward") -> pd.DataFrame:
    """Per (task, cycle, temperature): bound minus tuned heuristic of `metric`, paired by seed (mean [95 % CI]).

    Large headroom = where a learning agent can gain over the simple rule; ~0 = the rule is already at the bound.
    """
    h = rows[rows["policy"] == heuristic].set_index(["task", "cycle", "ambient_temp_c", "seed"])[metric]
    b = rows[rows["policy"] == bound].set_index(["task", "cycle", "ambient_temp_c", "seed"])[metric]
    cells: dict[tuple, list] = {}
    for key in h.index.intersection(b.index):
        cells.setdefault(key[:3], []).append(key)
    records = []
    for (task, cycle, temp), keys in cells.items():
        mean, lo, hi = paired_interval(b.loc[keys].to_numpy(float) - h.loc[keys].to_numpy(float))
        records.append({"task": task, "cycle": cycle, "ambient_temp_c": temp, "n_seeds": len(keys),
                        f"heuristic_{metric}": float(h.loc[keys].mean()), f"bound_{metric}": float(b.loc[keys].mean()),
                        "headroom": mean, "headroom_ci_lo": lo, "headroom_ci_hi": hi})
    return pd.DataFrame.from_records(records)


def headroom_markdown(headroom: pd.DataFrame, metric: str = "episode_reward") -> str:
    """Markdown of `headroom_table`."""
    head = ["task", "cycle", "T (degC)", "n", "tuned heuristic", "DP optimum", "headroom (optimum - heuristic) "
            "[95 % CI]"]
    return markdown(head, [[r["task"], r["cycle"], f"{r['ambient_temp_c']:g}", str(int(r["n_seeds"])),
                            _fmt(r[f"heuristic_{metric}"]), _fmt(r[f"bound_{metric}"]),
                            f"{_fmt(r['headroom'], 3)} [{_fmt(r['headroom_ci_lo'], 3)}, "
                            f"{_fmt(r['headroom_ci_hi'], 3)}]"]
                           for _, r in headroom.iterrows()], caption=f"Seed-mean {LABELS.get(metric, metric)}.")


def comfort_energy_table(rows: pd.DataFrame) -> pd.DataFrame:
    """The cabin tasks' comfort-energy trade per (task, cycle, temperature, policy): seed-mean battery Wh/km, grid
    Wh and comfort K s (outside the band while driving), and whether another policy of the cell dominates it (no
    more battery Wh/km and no more comfort K s, one of them less by more than 0.1 %): the non-dominated policies
    are the cell's comfort-energy front. Rows without `comfort_ks` (tasks without a cabin) are left out."""
    if "comfort_ks" not in rows:
        return pd.DataFrame()
    data = rows[rows["comfort_ks"].notna()]
    means = data.groupby(KEYS, sort=False)[["battery_wh_per_km", "grid_energy_wh", "comfort_ks"]].mean()
    means["n_seeds"] = data.groupby(KEYS, sort=False).size()
    out = means.reset_index()

    def dominated(r, cell: pd.DataFrame) -> bool:
        wh, ks = r["battery_wh_per_km"], r["comfort_ks"]
        tol_wh, tol_ks = 1e-3 * abs(wh), 1e-3 * max(abs(ks), 1.0)
        better = cell[(cell["battery_wh_per_km"] <= wh + tol_wh) & (cell["comfort_ks"] <= ks + tol_ks)
                      & ((cell["battery_wh_per_km"] < wh - tol_wh) | (cell["comfort_ks"] < ks - tol_ks))]
        return not better.empty

    out["on_front"] = [not dominated(r, out[(out["task"] == r["task"]) & (out["cycle"] == r["cycle"])
                                            & (out["ambient_temp_c"] == r["ambient_temp_c"])])
                       for _, r in out.iterrows()]
    return out


def comfort_energy_markdown(front: pd.DataFrame) -> str:
    """Markdown of `comfort_energy_table`."""
    head = ["task", "cycle", "T (degC)", "policy", "n", "battery Wh/km", "grid Wh", "comfort K*s", "on the front"]
    return markdown(head, [[*_cell_keys(r), str(int(r["n_seeds"])), _fmt(r["battery_wh_per_km"]),
                            _fmt(r["grid_energy_wh"]), _fmt(r["comfort_ks"]), "yes" if r["on_front"] else "no"]
                           for _, r in front.iterrows()],
                    caption="Seed means. On the front: no other policy of the cell uses less battery energy at no "
                            "worse comfort, or gives better comfort at no more battery energy (0.1 % tolerance).")


def target_table(rows: pd.DataFrame, *, learned: str, heuristic: str = "tuned-heuristic", bound: str = "dp-optimum",
                 cold_temps_c=(-20.0, 0.0), warm_temps_c=(25.0,), tolerance: float = 0.2) -> dict:
    """Issue 22's targets for one learned policy on the benchmark's episode rows (one task), by seed-mean reward:

    - `cold_at_heuristic`: cold cells (cycle x `cold_temps_c`) where learned >= heuristic - `tolerance`, of
      `cold_cells`;
    - `gap_closed_median`: median over the cold cells whose headroom (bound - heuristic, paired by seed) has a
      95 % CI excluding 0 of (learned - heuristic) / (bound - heuristic); nan when there is no such cell;
    - `warm_worse`: warm cells where learned - heuristic (paired by seed) has a 95 % CI entirely below 0.
    """
    reward = rows.set_index(["policy", "cycle", "ambient_temp_c", "seed"])["episode_reward"]
    cells = rows[rows["policy"] == learned][["cycle", "ambient_temp_c"]].drop_duplicates()
    out = {"policy": learned, "cold_cells": 0, "cold_at_heuristic": 0, "closed": [], "warm_cells": 0,
           "warm_worse": 0}
    for cycle, temp in cells.itertuples(index=False):
        seeds = sorted(rows[(rows["policy"] == learned) & (rows["cycle"] == cycle)
                            & (rows["ambient_temp_c"] == temp)]["seed"])
        v, h = (reward.loc[[(p, cycle, temp, s) for s in seeds]].to_numpy(float) for p in (learned, heuristic))
        if temp in cold_temps_c:
            out["cold_cells"] += 1
            out["cold_at_heuristic"] += int(v.mean() >= h.mean() - tolerance)
            b = reward.loc[[(bound, cycle, temp, s) for s in seeds]].to_numpy(float)
            _, lo, hi = paired_interval(b - h)
            if lo > 0 or hi < 0:
                out["closed"].append((v.mean() - h.mean()) / (b.mean() - h.mean()))
        elif temp in warm_temps_c:
            out["warm_cells"] += 1
            out["warm_worse"] += int(paired_interval(v - h)[2] < 0)
    out["gap_closed_median"] = float(np.median(out["closed"])) if out["closed"] else float("nan")
    return out


TARGET_COLD_CELLS_SHARE = 5 / 6   # issue 22: at the heuristic in >= 5 of 6 cold cells
TARGET_GAP_CLOSED = 0.5           # ... closing >= half of the heuristic -> optimum gap (median, cells with headroom)


def targets_frame(rows: pd.DataFrame, learned: list[str], *, heuristic: str = "tuned-heuristic",
                  bound: str = "dp-optimum") -> pd.DataFrame:
    """`target_table` of every learned policy on its task's rows, one line each, with whether it meets the
    targets: cold cells at the heuristic >= 5/6 of them, median gap closed >= 0.5 (or no cell with headroom),
    no warm cell worse beyond CI. Policies whose task lacks the heuristic or the bound are left out."""
    lines = []
    for name in learned:
        task_rows = rows[rows["task"].isin(rows.loc[rows["policy"] == name, "task"].unique())]
        if not {heuristic, bound} <= set(task_rows["policy"]):
            continue
        t = target_table(task_rows, learned=name, heuristic=heuristic, bound=bound)
        gap = t["gap_closed_median"]
        meets = (t["cold_at_heuristic"] >= TARGET_COLD_CELLS_SHARE * t["cold_cells"]
                 and (math.isnan(gap) or gap >= TARGET_GAP_CLOSED) and t["warm_worse"] == 0)
        lines.append({"task": task_rows["task"].iloc[0], "policy": name,
                      "cold_cells_at_heuristic": f"{t['cold_at_heuristic']} of {t['cold_cells']}",
                      "gap_closed_median": round(gap, 3), "cells_with_headroom": len(t["closed"]),
                      "warm_cells_worse": f"{t['warm_worse']} of {t['warm_cells']}", "meets_targets": meets})
    return pd.DataFrame(lines)
