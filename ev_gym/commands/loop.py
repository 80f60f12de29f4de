"""`ev-gym loop TRIP [TRIP ...] [--holdout TRIP ...] [--withhold heater,aircon] --report report.json`."""

from __future__ import annotations

import sys
from pathlib import Path


def add_arguments(parser) -> None:
    parser.add_argument("trips", nargs="+", help="trip files or shipped trip names (fit set)")
    parser.add_argument("--holdout", nargs="*", default=[], help="held-out trips")
    parser.add_argument("--withhold", default="", help="comma list of channels to drop: heater,aircon")
    parser.add_argument("--config", default=None, help="base config name/TOML or calibrated JSON")
    parser.add_argument("--report", required=True,
                        help="JSON report path (a .md is written beside it; both replaced if they exist)")
    parser.add_argument("--plots", default=None, help="directory for PNG plots (created if missing)")
    parser.add_argument("--quiet", action="store_true")


def run(args) -> int:
    from ev_gym.commands.common import withhold_channels
    from ev_gym.measured.load import load_trip
    from ev_gym.measured.model import load_model
    from ev_gym.measured.plausibility import check_distinct, check_holdout_disjoint
    from ev_gym.measured.report import write_markdown
    from ev_gym.outputs import OutputSet, check_dir, check_file

    report = check_file("--report", args.report)        # every output checked before any work
    md_path = check_file("--report (its .md)", Path(args.report).with_suffix(".md"))
    plots = check_dir("--plots", args.plots)
    withhold = withhold_channels(args.withhold)
    progress = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    base = load_model(args.config)
    fit_trips = [load_trip(t, withhold=withhold) for t in args.trips]
    hold = [load_trip(t, withhold=withhold) for t in args.holdout]
    check_distinct(fit_trips, args.trips, what="fit set")
    check_distinct(hold, args.holdout, what="--holdout")
    check_holdout_disjoint(fit_trips, hold)
    warnings = [w for t in (*fit_trips, *hold) for w in t.warnings]
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    from ev_gym.measured.loop import run_loop

    result = run_loop(fit_trips, hold, base=base, progress=progress)
    rep = result.report                # plain JSON-ready dict, input warnings included (loop.run_loop)
    with OutputSet() as outputs:       # the JSON, the Markdown and the plots together, or none of them
        outputs.write_json(report, rep)
        write_markdown(result, md_path, plots_dir=plots, output=outputs)
    print(f"report: {report}, {md_path}")
    for phase in ("before", "after"):
        for block in ("fit", "holdout"):
            m = rep[phase][block]
            if m:
                print(f"{phase:6s} {block:7s} energy_error {m['energy_error_frac']:+.3f} "
                      f"power_rmse {m['power_rmse_w']:.0f} W soc_mae {m['soc_mae_pct']:.2f} %")
    print("effects:", [e["name"] for e in rep["effects"]] or "none",
          "| unexplained structure:", rep["unexplained"]["structured"])
    return 0
