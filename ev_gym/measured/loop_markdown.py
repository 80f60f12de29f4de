"""Readable Markdown report with plots for a loop run."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plots(result, plots_dir: Path, output=None) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ev_gym.measured.replay import cabin_heater_w
    from ev_gym.measured.residuals import block_mean

    plots_dir.mkdir(parents=True, exist_ok=True)
    out = []
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for phase, style in (("before", "C3"), ("after", "C0")):
        y = np.concatenate([block_mean(r.residual("battery_power_w")) for r in getattr(result.replays, phase)])
        ax.plot(np.arange(y.size) * 10 / 60, y / 1000, style, lw=0.8, label=f"{phase} calibration")
    ax.axhline(0, color="k", lw=0.5)
    ax.set(xlabel="time over concatenated fit trips (min)", ylabel="power residual, 10 s mean (kW)")
    ax.legend()
    fig.tight_layout()
    p = plots_dir / "loop_residual.png"
    fig.savefig(output.path_for(p) if output else p, dpi=110)
    plt.close(fig)
    out.append(str(p))
    model = result.model
    if model.config.cabin.enabled:
        trips = [t for t in result.trips if "heater" in t.withheld]
        if trips:
            fig, ax = plt.subplots(figsize=(9, 3.5))
            off = 0.0
            for t in trips[:6]:
                inferred = cabin_heater_w(t, model)
                meas = t.withheld_value("heater")
                tt = (t.time_s + off) / 60
                ax.plot(tt, inferred / 1000, "C0", lw=1)
                if meas is not None:
                    ax.plot(tt, meas / 1000, "C1", lw=0.6)
                off += t.duration_s
            ax.set(xlabel="time over concatenated trips (min)", ylabel="heater power (kW)",
                   title="model's climate controller (blue) vs measured heater channel (orange)")
            fig.tight_layout()
            p = plots_dir / "loop_heater.png"
            fig.savefig(output.path_for(p) if output else p, dpi=110)
            plt.close(fig)
            out.append(str(p))
    return out


def write_markdown(result, path: Path, *, plots_dir=None, output=None) -> Path:
    """The Markdown report of a `loop.LoopResult` (and PNG plots in `plots_dir`). `output`: an
    `ev_gym.outputs.OutputSet` that replaces the files together when the run's outputs are committed (else
    they are written directly)."""
    rep = result.report
    lines = ["# Calibration loop report", "", f"Fit trips: {', '.join(rep.trips.fit)}",
             f"Holdout trips: {', '.join(rep.trips.holdout) or '-'}",
             f"Withheld channels: {', '.join(rep.trips.withheld) or '-'}", "",
             "| | set | energy error (pooled) | mean abs trip energy error | power RMSE (W) | SOC MAE (%) |",
             "|---|---|---|---|---|---|"]
    for phase in ("before", "after"):
        for block in ("fit", "holdout"):
            m = getattr(getattr(rep, phase), block)
            if m:
                lines.append(f"| {phase} | {block} | {m.energy_error_frac:+.3f} | "
                             f"{m.energy_error_abs_mean_frac:.3f} | {m.power_rmse_w:.0f} | "
                             f"{m.soc_mae_pct:.2f} |")
    for e in rep.excluded.trips:
        lines.append(f"\nExcluded from the fit: {e.trip} (starting energy error {e.energy_error_frac:+.2f} vs "
                     f"the fit set's median {e.median_frac:+.2f}, limit +-{e.limit_frac:.2f})")
    hc = rep.heater_check
    for block in ("fit", "holdout"):
        h = hc.get(block)
        if h:
            lines.append(f"\nInferred vs measured heater ({block}): correlation {h['correlation']:.2f}, energy ratio "
                         f"{h['energy_ratio']:.2f}; power RMSE with the measured HVAC declared instead "
                         f"{h['power_rmse_with_measured_hvac_w']:.0f} W")
    rt = rep.regen_torque_check
    if rt:
        lines.append(f"\nRegenerative torque: model cap {rt['model_cap_nm']:.1f} Nm; measured motor torque floor "
                     f"{rt['measured_floor_nm']:.1f} Nm ({rt['n_trips']} trips; "
                     f"{rt['braking_share_beyond_cap']:.2%} of braking samples beyond the cap)")
    lines += ["", "## Effects named", ""]
    for e in rep.effects:
        pars = ", ".join(f"{k} = {v:.4g} ± {e.uncertainty[k]:.2g}" for k, v in e.parameters.items())
        total = ""
        if e.interval_95 is not None:
            total = (f"; 95 % interval of the magnitude [{e.interval_95[0]:.4g}, {e.interval_95[1]:.4g}] (block "
                     f"sandwich{' + trip floor' if e.floor_measured else ', no measured trip floor'})")
        lines.append(f"- **{e.name}**: {pars}; error reduction {e.error_reduction_frac:.1%}{total}")
    if not rep.effects:
        lines.append("- none")
    for a in rep.ambiguous:
        if not a.adopted:
            joint = "; ".join(f"{e.name} {e.interval_95[0]:.4g} .. {e.interval_95[1]:.4g}" for e in a.fit_in_model
                              if e.interval_95 is not None)
            lines.append(f"- COMPENSATING (not adopted): {' / '.join(a.names)} (correlation {a.correlation:+.2f}); "
                         f"joint 95 % intervals: {joint}")
            continue
        lines.append(f"- TIE (not named): {' / '.join(a.names)} (dBIC {', '.join(f'{d:.1f}' for d in a.dbic)})")
    for p in rep.tradeoffs.pairs:
        a, b = p.names
        lines.append(f"- AMBIGUOUS (trade-off, correlation {p.correlation:+.2f}): {a} = {p.values[a]:.4g} ± "
                     f"{p.joint_stderr[a]:.2g} and {b} = {p.values[b]:.4g} ± {p.joint_stderr[b]:.2g} "
                     f"(joint{'' if p.in_model else ', refitted with the rival; not in the model'}): "
                     f"{p.note}")
    th = rep.battery_temperature
    if th:
        hold = (f"; holdout {th['holdout_rmse_before_k']:.2f} -> {th['holdout_rmse_after_k']:.2f} K"
                if th.get("holdout_rmse_before_k") is not None else "")
        lines += ["", f"Battery temperature (lumped): RMSE {th['rmse_before_k']:.2f} -> {th['rmse_after_k']:.2f} K "
                  f"on fit trips{hold}; heat capacity {th['heat_capacity_j_per_k']:.3g} ± "
                  f"{th['heat_capacity_stderr']:.2g} J/K, UA {th['ua_ambient_w_per_k']:.3g} ± "
                  f"{th['ua_ambient_stderr']:.2g} W/K."]
    u = rep.unexplained
    lines += ["", f"Unexplained: {u.note} (structured excess {u.structured_excess_frac:.2f} x noise)."]
    if plots_dir:
        for p in _plots(result, Path(plots_dir), output):
            lines += ["", f"![plot]({Path(p).resolve()})"]
    if output is not None:
        output.write_text(path, "\n".join(lines) + "\n")
    else:
        path.write_text("\n".join(lines) + "\n")
    return path
