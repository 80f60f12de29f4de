"""Run one drive cycle through the model and print the summary (optionally write the trace and a plot)."""

from __future__ import annotations

import argparse

from ev_gym.errors import OutputError
from ev_gym.report import format_summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cycle", default="udds", help="shipped cycle name or a CSV path (default udds)")
    parser.add_argument("--temp", type=float, default=25.0, help="ambient temperature, degC (default 25)")
    parser.add_argument("--soc", type=float, default=0.9, help="initial SOC, 0..1 (default 0.9)")
    parser.add_argument("--battery-temp", type=float, default=None, help="initial battery temperature, degC")
    parser.add_argument("--config", default=None, help="config name (configs/) or TOML path (default i3_tum)")
    parser.add_argument("--aux-w", type=float, default=0.0, help="extra constant electrical load, W")
    parser.add_argument("--out-of-range", choices=("raise", "clamp"), default="raise")
    parser.add_argument("--out", default=None, help="write the per-step trace to this CSV (replaced if it exists)")
    parser.add_argument("--plot", default=None, help="write a figure of the run to this PNG (replaced if it exists)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    from ev_gym.outputs import OutputSet, check_file, strict_json
    from ev_gym.simulate import simulate

    out, plot = check_file("--out", args.out), check_file("--plot", args.plot)   # before any work
    if out is not None and plot is not None and out.resolve() == plot.resolve():
        raise OutputError(f"--out and --plot name the same file {str(out)!r}")
    result = simulate(args.cycle, args.config, ambient_temp_c=args.temp, initial_soc=args.soc,
                      initial_battery_temp_c=args.battery_temp, aux_power_w=args.aux_w,
                      out_of_range=args.out_of_range, trace=bool(out or plot))
    print(strict_json(result.summary, indent=2) if args.json else format_summary(result.summary))
    with OutputSet() as outputs:   # the trace and the figure together, or neither
        if out:
            result.trace.to_csv(outputs.path_for(out), index=False)
        if plot:
            from ev_gym.plots import plot_run

            plot_run(result.trace, str(outputs.path_for(plot)),
                     title=f"{result.summary['cycle']} at {args.temp:g} degC")
    if out:
        print(f"trace written to {out}")
    if plot:
        print(f"figure written to {plot}")
    return 0
