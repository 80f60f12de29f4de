"""`ev-gym replay TRIP [--model calibrated.json]`: predicted vs measured for one trip."""

from __future__ import annotations


def add_arguments(parser) -> None:
    parser.add_argument("trip", help="trip file or shipped trip name")
    parser.add_argument("--model", default=None, help="calibrated JSON (from `loop`) or config name/TOML")
    parser.add_argument("--withhold", default="", help="comma list of channels to drop: heater,aircon")
    parser.add_argument("--no-declared-loads", action="store_true",
                        help="replay without the trip's declared extra load (notes such as '+70 kg')")
    parser.add_argument("--out", default=None, help="CSV of the step-aligned trace (replaced if it exists)")


def run(args) -> int:
    import pandas as pd

    from ev_gym.commands.common import withhold_channels
    from ev_gym.measured.calibrated_model import load_model
    from ev_gym.measured.load import load_trip
    from ev_gym.measured.replay import replay
    from ev_gym.measured.residuals import metrics
    from ev_gym.outputs import OutputSet, check_file

    out = check_file("--out", args.out)    # before any work
    trip = load_trip(args.trip, withhold=withhold_channels(args.withhold))
    rep = replay(trip, load_model(args.model), declared_loads=not args.no_declared_loads)
    m = metrics([rep])
    for r in trip.repairs:
        print(f"repair: {r.column} rows {list(r.rows)[:3]}: {r.action}")
    for w in trip.warnings:
        print(f"warning: {w}")
    if trip.meta.extra_mass_kg:
        print(f"declared extra load {trip.meta.extra_mass_kg:+.0f} kg ({trip.meta.note!r}): "
              + ("not applied (--no-declared-loads)" if args.no_declared_loads else "in the vehicle mass"))
    print(f"{trip.name}: energy_error {m['energy_error_frac']:+.3f}, power_rmse {m['power_rmse_w']:.0f} W, "
          f"soc_mae {m['soc_mae_pct']:.2f} %, voltage_rmse {m['voltage_rmse_v']:.1f} V")
    if out:
        cols = {"time_s": rep.time_s}
        for ch, v in rep.pred.items():
            cols[f"pred_{ch}"] = v
            if rep.meas[ch] is not None:
                cols[f"meas_{ch}"] = rep.meas[ch]
        with OutputSet() as outputs:
            pd.DataFrame(cols).to_csv(outputs.path_for(out), index=False)
    return 0
