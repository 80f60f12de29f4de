"""CPU seconds of the quick grid's episodes per task and policy, one episode at a time (`run.run_job`, the way
before issue 21's batching) beside the batched units the main job runs (`run.run_unit`), in one process.

Run: `python benchmarks/bench_benchmark_units.py [--seed 0]` (one benchmark seed: the 9 cycle x temperature cells
of every task and default policy, ~1/3 of `ev-gym benchmark`; the traced episodes of the main job are not
modelled). CPU time (`time.process_time`), not wall: on a shared machine wall time says more about the load.
Both ways run interleaved per unit, so load drifts hit them alike; the script prints the 1-minute load average.
Not a test: the figures depend on the machine.
"""

from __future__ import annotations

import argparse
import os
import time

import pandas as pd

FAMILY = {"baseline": "stock", "thermostat": "rules", "precondition-20min": "rules",
          "tuned-heuristic": "tuned heuristic", "mpc": "MPC", "dp-optimum": "optimum replay"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    from ev_gym.benchmark import policy_catalog as pol
    from ev_gym.benchmark import run
    from ev_gym.benchmark.episodes import warm_numba
    from ev_gym.benchmark.protocol import QUICK_GRID, load
    from ev_gym.benchmark.references import load_tuned

    protocol, catalog = load(), pol.Catalog.build()
    tasks = ["preheat", "regen_blend", "cabin", "all"]
    warm_numba(tasks)
    jobs = [j for j in run.build_jobs(tasks=tasks, policies=[*pol.DEFAULT_BUILTIN, *catalog.names],
                                      cycles=["us06", "cadc_urban", "munich_urban"], temps=QUICK_GRID[0],
                                      seeds=args.seed + 1, trace_cycle=None, trace_temp=None, tuned=load_tuned(),
                                      catalog=catalog, protocol=protocol) if j.seed == args.seed]
    for unit in run.batch_units(jobs)[:2]:   # first use of every compiled function and agent, untimed
        run.run_unit([jobs[i] for i in unit])
    records = []
    for unit in run.batch_units(jobs):
        unit_jobs = [jobs[i] for i in unit]
        start = time.process_time()
        for job in unit_jobs:
            run.run_job(job)
        one_by_one = time.process_time() - start
        start = time.process_time()
        run.run_unit(unit_jobs)
        records.append({"task": unit_jobs[0].task, "family": FAMILY.get(unit_jobs[0].policy, "learned agent"),
                        "episodes": len(unit_jobs), "one_by_one_cpu_s": one_by_one,
                        "main_job_cpu_s": time.process_time() - start})
    frame = pd.DataFrame(records).groupby(["task", "family"], as_index=False).sum()
    total = frame[["episodes", "one_by_one_cpu_s", "main_job_cpu_s"]].sum()
    frame.loc[len(frame)] = ["all tasks", "total", *total]
    frame["ratio"] = frame["one_by_one_cpu_s"] / frame["main_job_cpu_s"]
    print(f"seed {args.seed}; {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    print(frame.round(2).to_markdown(index=False))


if __name__ == "__main__":
    main()
