"""The benchmark grid: every (task, policy, cycle, temperature, seed) through `loop.run_episode`, in parallel
local processes, then tables and plots.

The evaluation protocol (held-out cycles, temperatures, seeds, env settings per task: reward weights,
initial-SOC range) comes from configs/benchmark.toml (`protocol.py`), which `agents.train` reads too, so every
policy of a task is scored on the objective the learned agents were trained for; only `cycle` and
`ambient_temp_c` are set by the grid. Learned policies come from policy providers (`policies.py`). Env seed
for benchmark seed i is `SEED_BASE + i` (it draws the initial SOC), the same for every policy: differences are
paired.
"""

from __future__ import annotations

import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import pandas as pd

from ev_gym.benchmark import policies as pol
from ev_gym.benchmark.loop import make_env, run_episode
from ev_gym.benchmark.protocol import task_env_kwargs  # noqa: F401  (re-exported: tune.py, benchmarks/)
from ev_gym.errors import ConfigError

SEED_BASE = 1000
TRACE_COLUMNS = ("soc", "battery_temp_c", "heater_w", "regen_frac", "battery_current_a", "speed_mps", "cabin_temp_c",
                 "power_cabin_heater_w")
_PANELS = {"SOC": "soc", "battery temp (degC)": "battery_temp_c", "heater (W)": "heater_w",
           "regen share": "regen_frac", "battery current (A)": "battery_current_a", "speed (m/s)": "speed_mps",
           "cabin temp (degC)": "cabin_temp_c", "cabin heater (W)": "power_cabin_heater_w"}
TRACE_PANELS = {task: {k: _PANELS[k] for k in keys} for task, keys in (
    ("preheat", ("SOC", "battery temp (degC)", "heater (W)", "speed (m/s)")),
    ("regen_blend", ("SOC", "regen share", "battery current (A)", "speed (m/s)")),
    ("both", ("SOC", "battery temp (degC)", "heater (W)", "regen share", "battery current (A)")),
    ("cabin", ("cabin temp (degC)", "cabin heater (W)", "SOC", "speed (m/s)")),
    ("all", ("cabin temp (degC)", "cabin heater (W)", "SOC", "battery temp (degC)", "heater (W)", "regen share")))}


@dataclass(frozen=True, slots=True)
class Job:
    """One grid cell x seed."""

    task: str
    policy: str
    cycle: str
    ambient_temp_c: float
    seed: int
    env_kwargs: dict = field(default_factory=dict, hash=False)
    tuned: dict = field(default_factory=dict, hash=False)
    trace: bool = False
    provider: Any = field(default=None, hash=False)  # a learned policy's PolicyProvider (None: built-in)


def run_job(job: Job) -> tuple[dict[str, Any], pd.DataFrame | None]:
    """Run one job; returns the result row (metrics + identifiers) and the trace if asked for."""
    env = make_env({**job.env_kwargs, "cycle": job.cycle, "ambient_temp_c": float(job.ambient_temp_c)})
    env_seed = SEED_BASE + job.seed
    extra: dict[str, Any] = {}
    if job.policy == pol.BOUND:
        from ev_gym.benchmark.references import open_loop_candidates

        best, curve = None, []
        for candidate in open_loop_candidates(job.task):
            metrics, _ = run_episode(candidate, env, seed=env_seed)
            curve.append([metrics["battery_energy_wh"], metrics["plating_metric_as"]])
            if best is None or metrics["episode_reward"] > best[0]["episode_reward"]:
                best = (metrics, candidate)
        if job.task == "regen_blend":  # energy-plating curve of the constant blends (table.equal_energy_table)
            extra["blend_curve"] = json.dumps(curve)
        metrics, rows = run_episode(best[1], env, seed=env_seed, trace=job.trace)
        extra["bound_choice"] = f"open-loop plugged={best[1].plugged_action} drive={best[1].drive_action}"
        if job.task == "regen_blend":
            from ev_gym.benchmark.references import lookahead_episode

            greedy, greedy_rows = lookahead_episode(env, seed=env_seed, trace=job.trace)
            if greedy["episode_reward"] > metrics["episode_reward"]:
                metrics, rows = greedy, greedy_rows
                extra["bound_choice"] = "one-step lookahead"
    elif job.policy in pol.BUILTIN:
        metrics, rows = run_episode(pol.builtin_policy(job.policy, job.task, job.tuned), env, seed=env_seed,
                                    trace=job.trace)
    else:
        policy, extra["agent_seed"] = pol.learned_policy(job.provider, job.policy, job.seed)
        metrics, rows = run_episode(policy, env, seed=env_seed, trace=job.trace)
    env.close()
    row = {"task": job.task, "policy": job.policy, "cycle": job.cycle, "ambient_temp_c": float(job.ambient_temp_c),
           "seed": job.seed, **{k: v for k, v in metrics.items() if k not in ("cycle", "ambient_temp_c", "task")},
           **extra}
    trace = pd.DataFrame(rows)[[c for c in TRACE_COLUMNS if rows and c in rows[0]]] if rows else None
    return row, trace


def _init_worker() -> None:
    """One thread per worker process for whatever a learned policy runs on (torch reads OMP_NUM_THREADS when a
    provider first imports it); the core does not import torch itself."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def run_jobs(jobs: list[Job], *, workers: int = 0, progress: bool = True) -> tuple[pd.DataFrame, dict]:
    """All jobs, in `workers` local processes (0 = all cores, 1 = in this process). Returns the rows and the
    traces by (task, policy)."""
    workers = workers or os.cpu_count() or 1
    results = []
    bar = _progress(len(jobs), progress)
    if workers == 1:
        for job in jobs:
            results.append(run_job(job))
            bar.update(1)
    else:
        # spawn: torch and numba are not fork-safe once initialised; children read numba's on-disk cache
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                                 initializer=_init_worker) as pool:
            for result in pool.map(run_job, jobs, chunksize=max(1, len(jobs) // (8 * workers))):
                results.append(result)
                bar.update(1)
    bar.close()
    rows = pd.DataFrame([r for r, _ in results])
    traces = {(job.task, job.policy): t for job, (_, t) in zip(jobs, results, strict=True) if t is not None}
    return rows, traces


def _progress(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc="benchmark episodes", disable=not enabled, unit="ep")


def build_jobs(*, tasks: list[str], policies: list[str], cycles: list[str], temps: list[float], seeds: int,
               trace_cycle: str | None, trace_temp: float | None, tuned: dict,
               catalog: pol.Catalog | None = None, protocol=None) -> list[Job]:
    """The grid: learned agents (from `catalog`) only on their own task, built-ins on every task; env settings
    per task from `protocol` (default: configs/benchmark.toml)."""
    from ev_gym.benchmark.protocol import load as load_protocol

    protocol = protocol or load_protocol()
    catalog = catalog or pol.Catalog({}, {})
    jobs = []
    for task in tasks:
        env_kwargs = protocol.env_kwargs(task)
        for policy in policies:
            learned = policy not in pol.BUILTIN
            if learned and catalog.task(policy) != task:
                continue
            if policy in pol.BUILTIN and not pol.builtin_applies(policy, task):  # e.g. no heater, no cabin action
                continue
            for cycle in cycles:
                for temp in temps:
                    for seed in range(seeds):
                        trace = cycle == trace_cycle and temp == trace_temp and seed == 0
                        jobs.append(Job(task, policy, cycle, float(temp), seed, env_kwargs, tuned, trace,
                                        catalog.provider(policy) if learned else None))
    return jobs


@dataclass
class BenchmarkResult:
    rows: pd.DataFrame
    summary: pd.DataFrame
    diff: pd.DataFrame
    position: pd.DataFrame
    traces: dict
    files: dict[str, Path]
    wall_time_s: float
    markdown: str


def run_benchmark(*, policies: list[str] | None = None, tasks: list[str] | None = None,
                  cycles: list[str] | None = None, temps: list[float] | None = None, seeds: int | None = None,
                  out: Path | None = None, workers: int = 0, progress: bool = True, plots: bool = True,
                  tuned: dict | None = None, agents_dir: str | None = None, providers: dict | None = None,
                  protocol: str | Path | None = None) -> BenchmarkResult:
    """Run the grid and write rows.csv, summary.{csv,md}, diff.{csv,md}, position.md, report.md and plots.

    Args:
        policies: built-in and learned policy names (default: built-ins + every provider's policies).
        cycles, temps, seeds: the grid (default: the protocol's held-out cycles, temps_c, seeds).
        agents_dir: passed to every installed provider as `directory` (its default when None).
        providers: name -> PolicyProvider used instead of the installed entry points.
        protocol: benchmark config path (default configs/benchmark.toml).
    """
    from ev_gym.benchmark import plots as plot_mod
    from ev_gym.benchmark import table
    from ev_gym.benchmark.protocol import load as load_protocol
    from ev_gym.benchmark.references import load_tuned
    from ev_gym.envs.env import CABIN_TASKS, CYCLE_SPLITS

    start = time.perf_counter()
    proto = load_protocol(protocol)
    temps = list(proto.temps_c if temps is None else temps)
    seeds = proto.seeds if seeds is None else seeds
    catalog = pol.Catalog.build(providers, str(agents_dir) if agents_dir else None)
    policies = list(policies or [*pol.BUILTIN, *catalog.names])
    if "baseline" not in policies:
        policies.insert(0, "baseline")
    learned = [p for p in policies if p not in pol.BUILTIN]
    if tasks is None:
        tasks = sorted({catalog.task(p) for p in learned}) or ["preheat", "regen_blend"]
        tasks += [t for t in CABIN_TASKS if t not in tasks]   # the cabin tasks: heuristic vs bound without agents
    held_out = proto.held_out_cycles
    cycles = list(cycles or ([held_out] if isinstance(held_out, str) else held_out))
    expanded = []
    for c in cycles:
        expanded.extend(CYCLE_SPLITS[c] if c in CYCLE_SPLITS else [c])
    cycles = expanded
    if seeds < 1:
        raise ConfigError(f"seeds = {seeds}: must be >= 1")
    tuned = load_tuned() if tuned is None else tuned
    trace_cycle = max(cycles, key=_cycle_duration)
    trace_temp = min(temps)
    jobs = build_jobs(tasks=tasks, policies=policies, cycles=cycles, temps=list(temps), seeds=seeds,
                      trace_cycle=trace_cycle, trace_temp=trace_temp, tuned=tuned, catalog=catalog, protocol=proto)
    rows, traces = run_jobs(jobs, workers=workers, progress=progress)
    summary = table.summary_table(rows)
    diff = table.diff_table(rows)
    position = table.position_table(rows, learned=learned, heuristic=pol.HEURISTIC, bound=pol.BOUND) \
        if pol.HEURISTIC in policies and pol.BOUND in policies and learned else pd.DataFrame()
    equal = table.equal_energy_table(rows)
    headroom = table.headroom_table(rows) if pol.HEURISTIC in policies and pol.BOUND in policies else pd.DataFrame()
    wall = time.perf_counter() - start
    md = _report(summary, diff, position, equal, tasks=tasks, cycles=cycles, temps=temps, seeds=seeds, wall_s=wall,
                 tuned=tuned, rows=rows, headroom=headroom,
                 sources=f"Protocol: {proto.source}. {catalog.describe()}")
    files: dict[str, Path] = {}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        for name, frame in (("rows", rows), ("summary", summary), ("diff", diff), ("position", position),
                            ("equal_energy", equal), ("headroom", headroom)):
            frame.to_csv(out / f"{name}.csv", index=False)
            files[f"{name}.csv"] = out / f"{name}.csv"
        (out / "report.md").write_text(md + "\n")
        files["report.md"] = out / "report.md"
        if plots:
            for task in tasks:
                files[f"energy_{task}"] = plot_mod.plot_energy_vs_temperature(
                    rows, out / f"benchmark_energy_{task}.png", task=task)
                task_traces = {p: t for (tk, p), t in traces.items() if tk == task}
                if task_traces:
                    files[f"traces_{task}"] = plot_mod.plot_traces(
                        task_traces, out / f"benchmark_traces_{task}.png",
                        title=f"{task}: {trace_cycle} at {trace_temp:g} degC, seed 0",
                        columns=TRACE_PANELS[task])
    return BenchmarkResult(rows, summary, diff, position, traces, files, wall, md)


def _cycle_duration(name: str) -> float:
    from ev_gym.cycles import load

    return load(name).duration_s


def _report(summary, diff, position, equal, *, tasks, cycles, temps, seeds, wall_s, tuned, rows,
            headroom=None, sources="") -> str:
    from ev_gym.benchmark import table

    parts = [f"# ev-gym benchmark\n\ntasks {', '.join(tasks)}; held-out cycles {', '.join(cycles)}; ambient "
             f"{', '.join(f'{t:g}' for t in temps)} degC; {seeds} seed(s); {len(rows)} episodes in {wall_s:.0f} s.",
             f"Tuned heuristic parameters: {tuned or 'defaults (not tuned)'}.", sources,
             "\n## Per policy: mean ± std over seeds\n", table.summary_markdown(summary),
             "\n## Policy minus baseline (paired by seed): mean [95 % CI], verdict\n",
             "'better'/'worse': the CI excludes 0; 'n.s.': it does not (no significant difference).\n",
             table.diff_markdown(diff)]
    from ev_gym.envs.env import CABIN_TASKS

    cabin_rows = rows[rows["task"].isin(CABIN_TASKS)]
    if not cabin_rows.empty:
        parts += ["\n## Cabin tasks: policy minus baseline (stock climate controller, no pre-conditioning), paired "
                  "by seed: mean [95 % CI], verdict\n",
                  table.diff_markdown(table.diff_table(cabin_rows, metrics=table.CABIN_DIFF_METRICS),
                                      metrics=table.CABIN_DIFF_METRICS)]
    if headroom is not None and not headroom.empty:
        parts += ["\n## Headroom: open-loop bound minus tuned heuristic, per cell (paired by seed)\n",
                  "Where it is large, a learning agent can gain over the simple rule; where it is ~0 or negative "
                  "the rule already sits at (or above) the bound's search family.\n",
                  table.headroom_markdown(headroom)]
    counts = table.significance_counts(diff)
    if not counts.empty:
        parts += ["\n## Reward vs baseline: number of (cycle, temperature) cells\n", _frame_md(counts)]
    if not position.empty and (rows["policy"] == "tuned-heuristic").any():
        vs_h = table.diff_table(rows[rows["policy"].isin([*position["policy"].unique(), "tuned-heuristic"])],
                                baseline="tuned-heuristic", metrics=("episode_reward",))
        counts_h = table.significance_counts(vs_h)
        if not counts_h.empty:
            parts += ["\n## Reward of the learned policies vs the tuned heuristic: number of cells\n",
                      _frame_md(counts_h)]
    if not equal.empty:
        parts += ["\n## Regen blending: plating at equal battery energy\n",
                  "Each policy's plating minus the plating of the constant regen blend that uses the same battery "
                  "energy on the same episode (interpolated on the bound's 11-blend curve), paired by seed.\n",
                  table.equal_energy_markdown(equal)]
    if not position.empty:
        parts += ["\n## Where the learned policies sit between the tuned heuristic and the open-loop bound\n",
                  table.position_markdown(position)]
    return "\n".join(parts)


def _frame_md(frame: pd.DataFrame) -> str:
    cols = [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in frame.iterrows():
        lines.append("| " + " | ".join(str(v) for v in r.to_numpy()) + " |")
    return "\n".join(lines)
