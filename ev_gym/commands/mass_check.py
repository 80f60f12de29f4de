"""`ev-gym mass-check TRIP [TRIP ...] --config calibrated.json [--withhold ...] [--report mass.json]`:
forced single-trip extra_mass fits, trips with a declared extra load ('+70 kg' notes) vs trips without."""

from __future__ import annotations

import json
import sys
from pathlib import Path


def add_arguments(parser) -> None:
    parser.add_argument("trips", nargs="+", help="trip files or shipped trip names")
    parser.add_argument("--config", default=None, help="base: config name/TOML or calibrated JSON")
    parser.add_argument("--withhold", default="", help="comma list of channels to drop: heater,aircon")
    parser.add_argument("--report", default=None, help="JSON output path")


def run(args) -> int:
    from ev_gym.errors import EvGymError
    from ev_gym.measured.load import load_trip
    from ev_gym.measured.mass import format_table, mass_check
    from ev_gym.measured.model import load_model

    withhold = [w for w in args.withhold.split(",") if w]
    try:
        trips = [load_trip(t, withhold=withhold) for t in args.trips]
        res = mass_check(trips, load_model(args.config))
    except EvGymError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(format_table(res))
    if args.report:
        Path(args.report).write_text(json.dumps(res, indent=1))
    return 0
