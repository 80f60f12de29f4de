"""The study's results beside this model's: Wh/km per cycle and temperature, the real-world cycle's energy,
losses, mean R_int and final SOC, for the study's 96s2p pack and the stock 96s1p pack, and for the validated
i3 (`i3_tum`, cabin heated: the study's main omission); and study-style figures.

The study's Oxford cycle is not public; `munich_urban` (a measured Munich trip, see cycles/PROVENANCE.md)
stands in for it, so that column compares like with like only in kind (urban, ~36 km/h mean).
"""

from __future__ import annotations

import argparse

from ev_gym.report import markdown_table

TEMPS_C = (25.0, 0.0, -20.0)
CYCLES = ("udds", "hwfet", "us06", "munich_urban")
LEGISLATIVE_INITIAL_SOC = 0.9
REAL_WORLD_INITIAL_SOC = 0.7  # as in the study
STUDY = {  # Table 6 (Wh/km) and Table 5 / text, per temperature 25 / 0 / -20 degC
    "wh_per_km": {"udds": (116, 121, 167), "hwfet": (144, 149, 206), "us06": (205, 227, 233),
                  "munich_urban": (128, 137, 169)},
    "real_world_energy_kwh": (2.98, 3.2, 3.9),
    "battery_loss_kj": (422, 952, 5967),
    "motor_loss_kj": (1461, 1473, 1484),
    "mean_r_int_ohm": (0.24, 0.47, 1.76),
    "final_soc_pct": (62, 61.5, 49),
}


DEFAULT_OUT = "out/replicate"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default=None,
                        help=f"directory for tables and figures (default {DEFAULT_OUT}, created with its parents; "
                             "a given directory is created if missing, its parent must exist; files are replaced)")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")


def run_grid(config) -> dict:
    """All cycles x temperatures for one config (name or ModelConfig); returns {(cycle, temp): SimResult}."""
    from ev_gym.simulate import simulate

    results = {}
    for cycle in CYCLES:
        soc0 = REAL_WORLD_INITIAL_SOC if cycle == "munich_urban" else LEGISLATIVE_INITIAL_SOC
        for temp in TEMPS_C:
            results[cycle, temp] = simulate(cycle, config, ambient_temp_c=temp, initial_soc=soc0)
    return results


def tables(results: dict, label: str) -> str:
    """Markdown tables comparing one config's results with the study's."""
    rows = []
    for cycle in CYCLES:
        row = [cycle]
        for i, temp in enumerate(TEMPS_C):
            row += [STUDY["wh_per_km"][cycle][i], round(results[cycle, temp].summary["wh_per_km"], 1)]
        rows.append(row)
    header = ["Wh/km"] + [f"{h} {t:g} degC" for t in TEMPS_C for h in ("study", "model")]
    out = [f"### {label}: energy consumption (Wh/km, chemical energy from the cells)", "",
           markdown_table(header, rows), ""]
    rw = [results["munich_urban", t].summary for t in TEMPS_C]
    detail = [
        ["overall energy (kWh)", *(x for i, s in enumerate(rw) for x in (STUDY["real_world_energy_kwh"][i],
                                                                        round(s["battery_energy_kwh"], 3)))],
        ["battery losses (kJ)", *(x for i, s in enumerate(rw) for x in (
            STUDY["battery_loss_kj"][i], round(3600 * s["energy_breakdown_kwh"]["battery_loss"])))],
        ["motor losses (kJ)", *(x for i, s in enumerate(rw) for x in (
            STUDY["motor_loss_kj"][i], round(3600 * s["energy_breakdown_kwh"]["motor_loss"])))],
        ["mean R_int = R0+R1 (ohm)", *(x for i, s in enumerate(rw) for x in (STUDY["mean_r_int_ohm"][i],
                                                                            round(s["mean_r_int_ohm"], 3)))],
        ["final SOC from 70 % (%)", *(x for i, s in enumerate(rw) for x in (STUDY["final_soc_pct"][i],
                                                                           round(100 * s["final_soc"], 1)))],
        ["peak battery power (kW)", *(x for s in rw for x in ("", round(s["max_battery_power_kw"], 1)))],
    ]
    if any(s["energy_breakdown_kwh"].get("cabin_hvac", 0.0) > 0 for s in rw):
        detail.append(["cabin heater + A/C (kWh, the study: none)",
                       *(x for s in rw for x in (0, round(s["energy_breakdown_kwh"]["cabin_hvac"], 3)))])
    out += [f"### {label}: real-world cycle (study: Oxford, 23.2 km; model: munich_urban, "
            f"{rw[0]['distance_km']:.1f} km)", "", markdown_table(["quantity"] + header[1:], detail), ""]
    return "\n".join(out)


def study_resistance_config():
    """Diagnostic: the study pack with R0, R1 scaled so the 25 degC real-world mean R_int equals the study's.

    Not a default and not a fit to the study's outputs: it isolates how much of the difference comes from
    the study's literature cell being more resistive than the i3's measured pack.
    """
    import dataclasses

    from ev_gym.config import load_config
    from ev_gym.simulate import simulate

    base = load_config("study_96s2p")
    mean_r = simulate("munich_urban", base, ambient_temp_c=25.0, initial_soc=REAL_WORLD_INITIAL_SOC,
                      trace=False).summary["mean_r_int_ohm"]
    factor = STUDY["mean_r_int_ohm"][0] / mean_r
    battery = dataclasses.replace(base.battery, resistance_factor=base.battery.resistance_factor * factor)
    return dataclasses.replace(base, name="study_96s2p_study_resistance", battery=battery), factor


def run(args: argparse.Namespace) -> int:
    from ev_gym.outputs import OutputSet, check_dir, default_dir

    out_dir = check_dir("--out", args.out) if args.out is not None else default_dir(DEFAULT_OUT)  # before any work
    text = ["# Replication of the study's tables", ""]
    summaries = {}
    scaled, factor = study_resistance_config()
    grid = (("study_96s2p", "study pack 96s2p", "study_96s2p"), ("i3_stock", "stock pack 96s1p", "i3_stock"),
            (scaled, f"diagnostic: study pack with R x {factor:.2f} (25 degC mean R_int = study's)", scaled.name),
            ("i3_tum", "validated i3 (configs/i3_tum.toml: calibrated on the TUM trips, cabin held at 22 degC by "
                       "its own climate controller from a cabin soaked at ambient; what the study left out)",
             "i3_tum"))
    with OutputSet() as outputs:   # tables, JSON and every figure together, or none
        for config, label, config_name in grid:
            results = run_grid(config)
            text.append(tables(results, label))
            summaries[config_name] = {f"{c}@{t:g}": r.summary for (c, t), r in results.items()}
            if not args.no_figures:
                from ev_gym.plots import plot_study_figures

                for cycle in ("munich_urban", "us06"):
                    path = out_dir / f"{config_name}_{cycle}.png"
                    plot_study_figures({t: results[cycle, t].trace for t in TEMPS_C}, str(outputs.path_for(path)),
                                       title=f"{label}, {cycle}")
                    text.append(f"figure: {path}")
                text.append("")
        report = "\n".join(text)
        outputs.write_text(out_dir / "replicate.md", report)
        outputs.write_json(out_dir / "replicate.json", summaries)
    print(report)
    return 0
