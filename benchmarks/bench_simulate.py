"""Speed of one UDDS through ev_gym (stock controls, 25 and -20 degC) beside FastSim 3, in one run.

    python benchmarks/bench_simulate.py [--repeats 200]

Prints median wall times and the ratio FastSim / ev_gym. FastSim 3 (`pip install fastsim`) runs its
bundled thermal BEV (2020 Chevrolet Bolt EV thrml) on its bundled UDDS; skipped, and said so, when
not installed. Target (issue 2): ev_gym >= 20x faster with the trace off.
"""

from __future__ import annotations

import argparse
import statistics
import time


def timings_ms(fn, repeats: int) -> tuple[float, float]:
    """(median, best) wall time of `fn` in ms; on a shared machine the best is the steadier figure."""
    fn()  # warm-up (JIT compile / cache load)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times), 1e3 * min(times)


def median_ms(fn, repeats: int) -> float:
    return timings_ms(fn, repeats)[0]


def fastsim_udds_ms(repeats: int) -> float | None:
    try:
        import fastsim
    except ImportError:
        return None
    veh = fastsim.Vehicle.from_resource("2020 Chevrolet Bolt EV thrml.yaml")
    cyc = fastsim.Cycle.from_resource("udds.csv")

    def run():
        fastsim.SimDrive(veh, cyc).run()

    return median_ms(run, max(5, repeats // 10))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()

    from ev_gym import cycles, simulate

    udds = cycles.load("udds")
    rows = []
    for temp_c in (25.0, -20.0):
        off, off_best = timings_ms(lambda t=temp_c: simulate(udds, ambient_temp_c=t, initial_soc=0.9, trace=False),
                                   args.repeats)
        on, on_best = timings_ms(lambda t=temp_c: simulate(udds, ambient_temp_c=t, initial_soc=0.9, trace=True),
                                 max(20, args.repeats // 5))
        rows.append((temp_c, off, on, off_best, on_best))
    fastsim_ms = fastsim_udds_ms(args.repeats)

    print(f"UDDS ({udds.speed_mps.size - 1} steps of {udds.dt_s:g} s), median of {args.repeats} runs")
    for temp_c, off, on, off_best, on_best in rows:
        print(f"  ev_gym {temp_c:+5.0f} degC: {off:7.3f} ms trace off, {on:7.3f} ms with pandas trace "
              f"(best: {off_best:.3f} / {on_best:.3f} ms)")
    if fastsim_ms is None:
        print("  fastsim: not installed (pip install fastsim) - no ratio")
        return
    print(f"  fastsim 3 (Bolt EV thrml, UDDS): {fastsim_ms:7.3f} ms")
    for temp_c, off, on, _, _ in rows:
        print(f"  ratio fastsim / ev_gym at {temp_c:+.0f} degC: {fastsim_ms / off:6.1f}x (trace off), "
              f"{fastsim_ms / on:6.1f}x (trace on)")


if __name__ == "__main__":
    main()
