"""`ev-gym mass-check TRIP [TRIP ...] --config calibrated.json [--withhold ...] [--report mass.json]`:
forced single-trip extra_mass fits, trips with a declared extra load ('+70 kg' notes) vs trips without, each
beside the measured noise floor (of the given trips without a declared load; the shipped floor when there are
fewer than five of them and the base is the shipped default with every channel fed); `--group B22,B23,...` fits a
shared load jointly."""

from __future__ import annotations

import sys


def add_arguments(parser) -> None:
    parser.add_argument("trips", nargs="+", help="trip files or shipped trip names")
    parser.add_argument("--config", default=None, help="base: config name/TOML or calibrated JSON")
    parser.add_argument("--withhold", default="", help="comma list of channels to drop: heater,aircon")
    parser.add_argument("--report", default=None, help="JSON output path (replaced if it exists)")
    parser.add_argument("--group", action="append", default=[], metavar="TRIP,TRIP,...",
                        help="trips that share a declared or suspected load, fitted jointly (repeatable); "
                             "'declared' = every trip with a declared extra load")


def _trip_names(spec: str, trips) -> list[str]:
    """Names in a --group list, each one of the mass-check's trips (a clear error otherwise)."""
    from ev_gym.errors import ConfigError

    known = {t.name for t in trips}
    names = [n for n in spec.split(",") if n]
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise ConfigError(f"--group {spec!r}: {unknown or 'no trip'} not among the trips of this mass-check "
                          f"({sorted(known)})")
    return names


def run(args) -> int:
    from ev_gym.commands.common import withhold_channels
    from ev_gym.measured.calibrated_model import load_model
    from ev_gym.measured.load import load_trip
    from ev_gym.measured.mass import format_table, mass_check, shipped_floor
    from ev_gym.measured.plausibility import check_distinct
    from ev_gym.outputs import OutputSet, check_file

    report = check_file("--report", args.report)    # before any work
    withhold = withhold_channels(args.withhold)
    base = load_model(args.config)
    trips = [load_trip(t, withhold=withhold) for t in args.trips]
    check_distinct(trips, args.trips)
    for w in (w for t in trips for w in t.warnings):
        print(f"warning: {w}", file=sys.stderr)
    groups = [tuple(t.name for t in trips if t.meta.extra_mass_kg > 0) if g == "declared"
              else tuple(_trip_names(g, trips)) for g in args.group]
    # the shipped floor was measured with every channel fed: it does not apply to a check with channels withheld
    res = mass_check(trips, base, groups=groups, fallback=None if withhold else shipped_floor(base))
    print(format_table(res))
    if report:
        with OutputSet() as outputs:
            outputs.write_json(report, res)
    return 0
