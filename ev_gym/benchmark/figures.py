"""Benchmark figures: energy (cabin tasks: range and comfort) vs ambient temperature per policy, and one episode's
traces (SOC, battery / cabin temperature, heater powers)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

ENERGY_PANELS = (("battery_wh_per_km", "battery Wh/km"), ("total_energy_wh", "total energy (Wh)"),
                 ("plating_metric_as", "plating risk (A s)"), ("episode_reward", "episode reward"))
CABIN_PANELS = (("estimated_range_km", "range (km)"), ("comfort_ks", "comfort: K s outside the band"),
                ("battery_wh_per_km", "battery Wh/km"), ("grid_energy_wh", "grid energy (Wh)"),
                ("episode_reward", "episode reward"))


def plot_energy_vs_temperature(rows: pd.DataFrame, path: Path, *, task: str, panels=None) -> Path:
    """One panel per metric: seed-and-cycle mean vs ambient temperature, one line per policy (error bar: std
    over seeds of the cycle-mean). `panels`: (metric, label) pairs; default ENERGY_PANELS, CABIN_PANELS for the
    cabin tasks."""
    from ev_gym.envs import tasks

    panels = panels or (CABIN_PANELS if tasks.get(task).needs_cabin else ENERGY_PANELS)
    data = rows[rows["task"] == task]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8))
    for ax, (metric, label) in zip(axes, panels, strict=True):
        for policy, group in data.groupby("policy", sort=False):
            per_seed = group.groupby(["ambient_temp_c", "seed"])[metric].mean().reset_index()
            stats = per_seed.groupby("ambient_temp_c")[metric].agg(["mean", "std"]).fillna(0.0)
            ax.errorbar(stats.index, stats["mean"], yerr=stats["std"], marker="o", ms=4, capsize=3, label=policy)
        ax.set_xlabel("ambient temperature (degC)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{task}: held-out cycles {', '.join(sorted(data['cycle'].unique()))} (mean over cycles, "
                 "bars: std over seeds)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_traces(traces: dict[str, pd.DataFrame], path: Path, *, title: str, columns: dict[str, str]) -> Path:
    """Chosen trace columns (SOC, battery temperature, applied controls, ...) over one episode, one line per
    policy.

    `columns` maps a panel label to the trace column, e.g. {"SOC": "soc", "battery temp (degC)": ...}.
    """
    labels = list(columns)
    fig, axes = plt.subplots(len(labels), 1, figsize=(9, 2.2 * len(labels)), sharex=True)
    for policy, trace in traces.items():
        x = trace.index.to_numpy() + 1
        for ax, label in zip(axes, labels, strict=True):
            if columns[label] in trace:
                ax.plot(x, trace[columns[label]], lw=0.9, label=policy, alpha=0.85)
    for ax, label in zip(axes, labels, strict=True):
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, ncol=3)
    axes[-1].set_xlabel("env step")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_comfort_energy(rows: pd.DataFrame, path: Path, *, task: str) -> Path:
    """The comfort-energy plane of a cabin task: one panel per ambient temperature, battery Wh/km (x) against
    comfort K s outside the band (y), one point per (policy, held-out cycle) at its seed mean (colour: policy,
    marker: cycle). Down-left is better in both; a policy that trades comfort for energy moves up-left."""
    data = rows[(rows["task"] == task) & rows["comfort_ks"].notna()]
    temps = sorted(data["ambient_temp_c"].unique())
    policies = list(dict.fromkeys(data["policy"]))
    markers = dict(zip(sorted(data["cycle"].unique()), "osD^vP*X", strict=False))
    fig, axes = plt.subplots(1, len(temps), figsize=(4.2 * len(temps), 3.8), squeeze=False)
    means = data.groupby(["ambient_temp_c", "policy", "cycle"], sort=False)[["battery_wh_per_km", "comfort_ks"]].mean()
    for ax, temp in zip(axes[0], temps, strict=True):
        for i, policy in enumerate(policies):
            for cycle, marker in markers.items():
                if (temp, policy, cycle) in means.index:
                    wh, ks = means.loc[(temp, policy, cycle)]
                    ax.plot(wh, ks, marker=marker, color=f"C{i % 10}", ls="none", ms=6,
                            label=policy if cycle == next(iter(markers)) else None)
        ax.set_title(f"{temp:g} degC", fontsize=9)
        ax.set_xlabel("battery Wh/km")
        ax.set_ylabel("comfort: K s outside the band")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{task}: comfort vs battery energy per policy, seed means (markers: "
                 f"{', '.join(f'{m} {c}' for c, m in markers.items())})", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
