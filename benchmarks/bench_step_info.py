"""Cost of the per-step info: env-steps/s of 4 sync envs (gym.make_vec "sync") with the default info and with
`step_info=False`, measured alternately in the same run, plus the native vector env for reference.

Run: `python benchmarks/bench_step_info.py` (`--quick` for shorter windows). Not a test: numbers depend on the
machine and its load; the script prints the CPU count and the 1-minute load average with the results. The
ratio (without / with info) is the figure to compare between machines.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import numpy as np

import ev_gym  # noqa: F401  (registers EVColdCycle-v0)

N_ENVS = 4
ENV_KWARGS = {"task": "both", "cycle": "train", "ambient_temp_c": (-25.0, 10.0), "preconditioning_s": 60.0}


def steps_per_s(mode: str, step_info: bool, seconds: float) -> float:
    """Env steps per second (N_ENVS sub-env steps per call) of gym.make_vec in `mode`, constant actions."""
    envs = gym.make_vec("EVColdCycle-v0", num_envs=N_ENVS, vectorization_mode=mode, step_info=step_info,
                        **ENV_KWARGS)
    envs.reset(seed=0)
    actions = np.zeros(envs.action_space.shape, dtype=np.float32)
    for _ in range(50):  # warm-up (JIT, caches)
        envs.step(actions)
    calls, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        envs.step(actions)
        calls += 1
    rate = N_ENVS * calls / (time.perf_counter() - t0)
    envs.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="shorter timing windows")
    parser.add_argument("--repeats", type=int, default=3, help="alternating measurements per setting (best kept)")
    args = parser.parse_args()
    seconds = 0.5 if args.quick else 2.0
    print(f"python {platform.python_version()}, gymnasium {gym.__version__}, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f}; {N_ENVS} envs, {ENV_KWARGS}")
    for mode in ("sync", "vector_entry_point"):
        best = {True: 0.0, False: 0.0}
        for _ in range(args.repeats):  # alternate, so load changes hit both settings alike
            for step_info in (True, False):
                best[step_info] = max(best[step_info], steps_per_s(mode, step_info, seconds))
        print(f"{mode:>18}: with info {best[True]:>10,.0f} env-steps/s, step_info=False {best[False]:>10,.0f} "
              f"env-steps/s, ratio {best[False] / best[True]:.2f}")


if __name__ == "__main__":
    main()
