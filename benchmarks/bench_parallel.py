"""The execution layer, measured side by side in one run (each case in a fresh clone = a cold numba cache).

    python benchmarks/bench_parallel.py [--workers 2]

1. Numba warm-up before fan-out: the first episode of each of `workers` local workers, with a cold cache,
   without warm-up (every worker compiles the kernel) and with it (the driver compiles once, workers load the
   cache). Reports the warm-up time, each worker's first job, the wall time to all first jobs and the CPU
   seconds spent compiling/loading (sum over processes).
2. Start-up of the backends: local process pool (first trivial job back) vs a local Ray instance.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CASE = r'''
import json, os, sys, time
from ev_gym.benchmark.episodes import warm_numba
from ev_gym.benchmark.protocol import task_env_kwargs
from ev_gym.benchmark.run import Job, run_job
from ev_gym.parallel import Backend, Executor

def timed(job):
    t = time.perf_counter()
    run_job(job)
    return time.perf_counter() - t, os.getpid()

if __name__ == "__main__":
    warm, workers = sys.argv[1] == "warm", int(sys.argv[2])
    kw = task_env_kwargs("regen_blend")
    jobs = [Job("regen_blend", "baseline", "us06", -10.0, s, kw) for s in range(workers)]
    times = {}
    def warmup():
        t = time.perf_counter()
        warm_numba(["regen_blend"])
        times["warmup_s"] = time.perf_counter() - t
    start = time.perf_counter()
    with Executor(Backend("local", workers=workers), warmup=warmup if warm else None) as ex:
        first = ex.map(timed, jobs)
    print(json.dumps({"warmup_s": times.get("warmup_s", 0.0), "first_job_s": [f[0] for f in first],
                      "workers_used": len({f[1] for f in first}), "wall_s": time.perf_counter() - start}))
'''

STARTUP = r'''
import json, sys, time
from ev_gym.parallel import Backend, run_map

def one(x):
    return x

if __name__ == "__main__":
    t = time.perf_counter()
    run_map(one, [0], backend=Backend(sys.argv[1], workers=2))
    print(json.dumps({"backend": sys.argv[1], "first_result_s": time.perf_counter() - t}))
'''


def _fresh_clone(tmp: Path, name: str) -> Path:
    dest = tmp / name
    subprocess.run(["git", "clone", "-q", str(ROOT), str(dest)], check=True)
    return dest


def _run(clone: Path, script: str, *args: str) -> dict:
    path = clone / "_bench_case.py"
    path.write_text(script)
    env = {**os.environ, "PYTHONPATH": str(clone), "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, str(path), *args], cwd=clone, env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        cold = _run(_fresh_clone(Path(tmp), "cold"), CASE, "cold", str(args.workers))
        warm = _run(_fresh_clone(Path(tmp), "warm"), CASE, "warm", str(args.workers))
        clone = _fresh_clone(Path(tmp), "startup")
        starts = [_run(clone, STARTUP, "local")]
        try:
            import ray  # noqa: F401

            starts.append(_run(clone, STARTUP, "ray"))
        except ImportError:
            print("(ray not installed: Ray start-up not measured)")
    for name, r in (("no warm-up", cold), ("warm-up", warm)):
        firsts = ", ".join(f"{t:.1f}" for t in r["first_job_s"])
        print(f"{name:10s}: warm-up {r['warmup_s']:.1f} s, first job per worker [{firsts}] s, "
              f"wall {r['wall_s']:.1f} s, compile/load CPU {r['warmup_s'] + sum(r['first_job_s']):.1f} s "
              f"({r['workers_used']} workers)")
    for s in starts:
        print(f"start-up {s['backend']:5s}: first result after {s['first_result_s']:.2f} s")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
