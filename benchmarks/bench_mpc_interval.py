"""The MPC's plugged-in re-plan interval: episode reward and CPU seconds of the `mpc` reference on the quick grid
at several `plugged_interval_s`, the same episodes side by side in one process.

Run: `python benchmarks/bench_mpc_interval.py [--intervals 30,120,300,600] [--tasks all,cabin,preheat]`
(the held-out cycles x the quick grid's temperatures and seeds; the driving interval and horizon as in
configs/benchmark.toml). Prints, per interval, the reward change against the first interval (mean, min, max, by
task) and the CPU seconds and decisions per task. CPU time (`time.process_time`), not wall: on a shared machine
wall time says more about the load. One untimed episode first compiles or loads the kernel. Not a test.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import time

import pandas as pd


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--intervals", default="30,120,300,600", help="plugged_interval_s values (s), comma-separated")
    parser.add_argument("--tasks", default="all,cabin,preheat")
    args = parser.parse_args()
    from ev_gym.benchmark.episodes import SEED_BASE, make_env, run_episode
    from ev_gym.benchmark.mpc import MPCPolicy
    from ev_gym.benchmark.protocol import QUICK_GRID, load, task_env_kwargs

    intervals = [float(x) for x in args.intervals.split(",")]
    protocol = load()
    cycles = ["us06", "cadc_urban", "munich_urban"]
    temps, n_seeds = QUICK_GRID
    rows = []
    first = True
    for task, cycle, temp, seed in itertools.product(args.tasks.split(","), cycles, temps, range(n_seeds)):
        kwargs = {**task_env_kwargs(task), "cycle": cycle, "ambient_temp_c": temp}
        if first:   # compile or load the kernel, untimed
            run_episode(MPCPolicy(kwargs, protocol.mpc), make_env(kwargs), seed=SEED_BASE)
            first = False
        for interval_s in intervals:
            settings = dataclasses.replace(protocol.mpc, plugged_interval_s=interval_s)
            policy = MPCPolicy(kwargs, settings)
            start = time.process_time()
            metrics, _ = run_episode(policy, make_env(kwargs), seed=SEED_BASE + seed)
            rows.append({"task": task, "cycle": cycle, "ambient_temp_c": temp, "seed": seed,
                         "plugged_interval_s": interval_s, "episode_reward": metrics["episode_reward"],
                         "cpu_s": time.process_time() - start, "decisions": len(policy.decision_ms)})
    frame = pd.DataFrame(rows)
    rewards = frame.pivot_table(index=["task", "cycle", "ambient_temp_c", "seed"], columns="plugged_interval_s",
                                values="episode_reward")
    for interval_s in intervals[1:]:
        delta = rewards[interval_s] - rewards[intervals[0]]
        print(f"plugged_interval_s {interval_s:g} minus {intervals[0]:g}: reward mean {delta.mean():+.4f}, "
              f"min {delta.min():+.4f}, max {delta.max():+.4f} over {delta.size} episodes")
        print(delta.groupby("task").agg(["mean", "min", "max"]).round(4).to_string(), "\n")
    print(frame.groupby(["task", "plugged_interval_s"])[["cpu_s", "decisions"]].sum().round(2).to_string())


if __name__ == "__main__":
    main()
