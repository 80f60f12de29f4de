"""``ev-gym benchmark``: every policy through the same evaluation loop on the held-out cycles.

Prints (and writes to --out) the table of mean +/- std over seeds of battery Wh/km, grid Wh, total energy,
plating-risk metric, final SOC, estimated range, missed trace points and episode reward; each policy minus
the baseline with a paired 95 % confidence interval; where the learned agents sit between the tuned
heuristic and the open-loop bound; and plots (energy vs temperature, SOC/battery temperature traces).
The grid runs in parallel local processes (--workers, default: all cores).

Defaults (the quick grid; measured time from a fresh clone in the README): built-ins + every policy of the
installed policy providers (the shipped agents in agents/trained), the held-out split of configs/benchmark.toml
(us06, cadc_urban, munich_urban), -20,0,25 degC, 3 seeds, the env settings per task of the protocol.
`--full`: the protocol's paper-size grid (temps_c x seeds of configs/benchmark.toml: -20,-10,0,10,25 degC x 5
seeds, about 3x the episodes). Explicit --temps / --seeds override either.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from ev_gym.benchmark.protocol import QUICK_GRID
from ev_gym.errors import ConfigError
from ev_gym.parallel import BACKENDS

INTERRUPTED_EXIT = 130  # 128 + SIGINT, the shell's convention
# (temperatures degC, seeds) of the default quick grid; --full takes the protocol's (configs/benchmark.toml)


def _csv(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def _temps(text: str) -> list[float]:
    try:
        return [float(t) for t in _csv(text)]
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"--temps {text!r}: expected comma-separated numbers") from err


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # Let `--temps -20,-10,0` through: argparse would take "-20,-10,0" for an option (its negative-number
    # test knows single numbers only). Private attribute, stable since Python 3.2; `--temps=-20,...` also works.
    parser._negative_number_matcher = re.compile(r"^-\d+$|^-\d*\.\d+$|^-?[\d.]+(,-?[\d.]+)+$")
    parser.add_argument("--policies", type=_csv, default=None,
                        help="comma-separated: baseline, thermostat, precondition-20min, tuned-heuristic, "
                             "dp-optimum, mpc, schedule-search and/or trained agent names (e.g. preheat-ppo); "
                             "default: the built-ins except schedule-search + shipped agents")
    parser.add_argument("--tasks", type=_csv, default=None,
                        help="tasks to benchmark (default: those of the learned policies; --full adds cabin and all)")
    parser.add_argument("--cycles", type=_csv, default=None,
                        help="cycle names or a split (default: the held-out split 'test')")
    parser.add_argument("--temps", type=_temps, default=None,
                        help="ambient temperatures (degC), comma-separated; default -20,0,25 (--full: the "
                             "protocol's temps_c)")
    parser.add_argument("--seeds", type=int, default=None,
                        help="env seeds (and training seeds of learned agents); default 3 (--full: the protocol's)")
    parser.add_argument("--full", action="store_true",
                        help="the paper-size grid of the protocol (default: the quick 3 x 3 grid)")
    parser.add_argument("--protocol", type=Path, default=None,
                        help="benchmark config: held-out cycles, temperatures, seeds, env settings per task "
                             "(default configs/benchmark.toml)")
    parser.add_argument("--out", type=Path, default=Path("benchmark_results"), help="output directory")
    parser.add_argument("--workers", type=int, default=0,
                        help="local processes, or CPUs of a local Ray instance (0 = all cores, 1 = serial)")
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="local: spawned local processes (default); ray: Ray tasks (pip install -e '.[ray]')")
    parser.add_argument("--address", default=None,
                        help="Ray cluster address (host:port or auto; --backend ray only); default: a local "
                             "Ray instance")
    parser.add_argument("--agents-dir", type=Path, default=None,
                        help="directory given to the policy providers (trained agents; default agents/trained)")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--brief", action="store_true",
                        help="print only the difference / position tables (the full report is in --out/report.md)")


def run(args: argparse.Namespace) -> int:
    from ev_gym.benchmark import run_benchmark
    from ev_gym.parallel import Backend

    temps, seeds = args.temps, args.seeds  # None: the protocol's grid (--full)
    if not args.full:
        temps = temps if temps is not None else QUICK_GRID[0]
        seeds = seeds if seeds is not None else QUICK_GRID[1]
    if seeds is not None and seeds < 1:
        raise ConfigError(f"--seeds {seeds}: must be >= 1")
    backend = Backend(args.backend, address=args.address, workers=args.workers)
    try:
        result = run_benchmark(policies=args.policies, tasks=args.tasks, cycles=args.cycles, temps=temps,
                               seeds=seeds, out=args.out, workers=args.workers,
                               progress=not args.no_progress, plots=not args.no_plots, agents_dir=args.agents_dir,
                               protocol=args.protocol, backend=backend, cabin_tasks=args.full)
    except KeyboardInterrupt:  # outside the episodes (set-up, tables, writing): nothing of this run was written
        print("ev-gym benchmark: interrupted; no results written", file=sys.stderr)
        return INTERRUPTED_EXIT
    if result.partial:
        print(f"ev-gym benchmark: interrupted: {len(result.rows)} of {result.n_jobs} episodes finished, written "
              f"to {args.out} marked partial (run.json, report.md)", file=sys.stderr)
        return INTERRUPTED_EXIT
    print(_short(result.markdown) if args.brief else result.markdown)
    print(f"\nwrote {', '.join(sorted(str(p) for p in result.files.values()))}")
    return 0


def _short(markdown: str) -> str:
    """The report without the long per-policy table (kept in report.md)."""
    head, _, rest = markdown.partition("\n## Per policy: mean ± std over seeds\n")
    _, _, tail = rest.partition("\n## Policy minus baseline")
    return head + "\n(per-policy mean ± std table: report.md / summary.md in --out)\n\n## Policy minus baseline" + tail
