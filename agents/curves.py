"""Learning curves: held-out score against env steps, mean and spread over training seeds, as CSV + plot.

    python -m ev_gym_agents.curves --task preheat [--seeds 0-2] [--scale 10] [--points 10]
                            [--temps -20,0,25] [--cycles test] [--yardstick optimum|heuristic] [--out out/curves]
    python -m ev_gym_agents.curves --task preheat --from-agents agents/trained [--out docs/curves]

`--from-agents DIR` trains nothing: it reads the held-out curve each training run recorded in its metadata
(`held_out_curve`, `[train].curve_temps_c`: the same held-out episodes scored at every validation evaluation and
for the final model, scoring only, never selecting) and writes the same files.

An imitation config (`[imitation]`, `[train].total_timesteps = 0`, e.g. `--config all_dp_bc`) has a curve over
demonstrations instead: per seed, a fresh policy fitted to the first n of its DP demonstrations (agents/imitation.py),
n at the same points of the shipped count (`[imitation].episodes`) and of `scale` x it.

One run per seed trains the task's agent config (configs/agents/<task>_ppo.toml, the new vector-env path) for
`scale` x its shipped budget (`[train].total_timesteps` decisions) and scores the current policy every
1/`points` of the SHIPPED budget up to it, then on a log-spaced grid up to `scale` x. PPO's learning rate and clip
range are constant in the shipped configs, so the curve up to 1x is the shipped run's own curve.

Score: the mean episode reward on fixed held-out episodes (the protocol's held-out cycles x `--temps`, env seed
`SEED_BASE` of the benchmark, stepped every second through `ev_gym.benchmark.episodes.run_episode` like the
benchmark), as a share of the yardstick's gain over stock: (agent - stock) / (yardstick - stock). 0 = stock,
1 = the yardstick. The yardstick is the benchmark's DP hindsight optimum (`--yardstick optimum`, read from the
shipped cache for the quick grid's cells, solved on the spot otherwise) or the tuned heuristic (`heuristic`). The
references (stock, tuned heuristic, yardstick) are scored once on the same episodes and written beside.

Writes `<out>/curves_<task>.csv` (one row per seed x evaluation), `<out>/curves_<task>_summary.csv` (mean, std,
min, max over seeds per point) and `<out>/curves_<task>.png`. Read a curve as: still rising at 10x -> limited
by samples; flat well below the yardstick at both budgets -> limited by the algorithm or by what the
observation shows (the seeds' spread separates the two: a wide spread at a plateau points to optimisation).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from ev_gym.envs import tasks
from ev_gym.errors import ConfigError, EvGymError
from ev_gym.outputs import check_dir, default_dir

from .config import AgentConfig, load
from .held_out import HeldOut
from .train import acting_policy, build_model, parse_seeds, residual_of, training_env

DEFAULT_OUT = "out/curves"   # under the current directory, created with its parents; the shipped docs/curves/ by --out
YARDSTICKS = ("optimum", "heuristic")


def reference_rewards(task: str, held_out: HeldOut, yardstick: str) -> dict[str, float]:
    """Mean held-out reward of stock, the tuned heuristic and the yardstick (optimum: the DP job, cached or solved)."""
    from ev_gym.benchmark import policy_catalog as pol

    out = {"stock": held_out.mean_reward(pol.builtin_policy("baseline", task)),
           "tuned_heuristic": held_out.mean_reward(pol.builtin_policy(pol.HEURISTIC, task))}
    if yardstick == "optimum":
        from ev_gym.benchmark.run import Job, run_job

        rewards = [run_job(Job(task, pol.OPTIMUM, kw["cycle"], kw["ambient_temp_c"], held_out.seed_index,
                               {k: v for k, v in kw.items() if k not in ("cycle", "ambient_temp_c")}))[0]
                   ["episode_reward"] for kw in held_out.episodes]
        out["yardstick"] = float(np.mean(rewards))
    else:
        out["yardstick"] = out["tuned_heuristic"]
    return out


def share_of_gain(reward: float, stock: float, yardstick: float) -> float:
    """(reward - stock) / (yardstick - stock); NaN when the yardstick gains nothing over stock."""
    gain = yardstick - stock
    return (reward - stock) / gain if abs(gain) > 1e-12 else float("nan")


def evaluation_points(budget: int, scale: float, points: int, rollout: int) -> list[int]:
    """Decisions at which to score: `points` even steps up to `budget`, then log-spaced to scale x budget;
    rounded up to whole rollouts (PPO stops only between rollouts)."""
    even = np.linspace(budget / points, budget, points)
    extra = np.geomspace(budget, scale * budget, max(2, points // 2))[1:] if scale > 1 else np.empty(0)
    return sorted({int(np.ceil(x / rollout) * rollout) for x in (*even, *extra)})


def curve_one_seed(cfg: AgentConfig, held_out: HeldOut, refs: dict[str, float], *, scale: float,
                   points: int) -> list[dict]:
    """Train one seed to scale x the budget, scoring the policy at `evaluation_points`."""
    tp = cfg.train
    residual = residual_of(cfg)
    env, _ = training_env(cfg, residual)
    model = build_model(cfg, env, seed=tp.seed)
    rollout = tp.n_envs * int(cfg.algo_kwargs.get("n_steps", 1))
    rows, start = [], time.perf_counter()
    for decisions in evaluation_points(tp.total_timesteps, scale, points, rollout):
        finite = learn_until_diverged(model, decisions - model.num_timesteps)
        reward = held_out.mean_reward(acting_policy(model, cfg, residual)) if finite else float("nan")
        rows.append({"task": cfg.task, "seed": tp.seed, "decisions": int(model.num_timesteps),
                     "env_steps": int(model.num_timesteps) * tp.action_repeat,
                     "budget_frac": model.num_timesteps / tp.total_timesteps, "held_out_reward": reward,
                     "share_of_gain": share_of_gain(reward, refs["stock"], refs["yardstick"]),
                     "diverged": not finite, "wall_s": round(time.perf_counter() - start, 1)})
        if not finite:
            print(f"{cfg.name} seed {tp.seed}: diverged (policy parameters not finite) by {rows[-1]['env_steps']:,} "
                  f"env steps; its curve ends there ({rows[-1]['wall_s']:.0f} s)", flush=True)
            break
        print(f"{cfg.name} seed {tp.seed}: {rows[-1]['env_steps']:,} env steps, held-out reward {reward:.3f}, share "
              f"{rows[-1]['share_of_gain']:.3f} ({rows[-1]['wall_s']:.0f} s)", flush=True)
    env.close()
    return rows


def _finite(model) -> bool:
    return all(bool(p.isfinite().all()) for p in model.policy.parameters())


def learn_until_diverged(model, decisions: int) -> bool:
    """`model.learn` for `decisions` more; False when training diverged (a policy parameter is no longer finite:
    torch's distribution check raises ValueError on the next rollout, or the last update left a NaN), True
    otherwise. Any other error is raised."""
    try:
        model.learn(total_timesteps=decisions, reset_num_timesteps=False)
    except ValueError:
        if _finite(model):
            raise
        return False
    return _finite(model)


def summarise(rows: pd.DataFrame) -> pd.DataFrame:
    """Mean, std, min, max of the score over seeds at each evaluation point (an imitation curve's points are its
    demonstration counts: the seeds' demonstrations differ in env steps, whose mean is kept)."""
    by_demos = "demo_episodes" in rows
    grouped = rows.groupby(["task", "demo_episodes", "budget_frac"] if by_demos
                           else ["task", "decisions", "env_steps", "budget_frac"])
    out = grouped["share_of_gain"].agg(["mean", "std", "min", "max", "count"]).add_prefix("share_")
    out = out.join(grouped["held_out_reward"].mean().rename("held_out_reward_mean"))
    if by_demos:
        out = out.join(grouped["env_steps"].mean().round().astype(int))
    return out.reset_index()


def imitation_curve_one_seed(cfg: AgentConfig, held_out: HeldOut, refs: dict[str, float], *, scale: float,
                             points: int) -> list[dict]:
    """An [imitation] config's curve for one seed: a fresh policy fitted (agents/imitation.py, selected on the
    validation episodes) to the first n of the seed's demonstrations, n at `evaluation_points` of the shipped
    count up to scale x it; each fit scored on `held_out`."""
    from .imitation import clone, demonstrations
    from .validation import VectorValidation

    tp, params = cfg.train, cfg.imitation
    counts = evaluation_points(params.episodes, scale, points, 1)
    start = time.perf_counter()
    demos = demonstrations(cfg, max(counts), tp.seed)
    validation, rows = VectorValidation(cfg), []
    env, _ = training_env(cfg)
    for n in counts:
        model, subset = build_model(cfg, env, seed=tp.seed), demos.first(n)
        clone(model.policy, subset, params, seed=tp.seed,
              score=lambda _, m=model: float(validation.rewards(acting_policy(m, cfg, None)).mean()))
        reward = held_out.mean_reward(acting_policy(model, cfg, None))
        rows.append({"task": cfg.task, "seed": tp.seed, "demo_episodes": n, "decisions": 0,
                     "env_steps": subset.n_pairs, "budget_frac": n / params.episodes,
                     "held_out_reward": reward,
                     "share_of_gain": share_of_gain(reward, refs["stock"], refs["yardstick"]),
                     "diverged": False, "wall_s": round(time.perf_counter() - start, 1)})
        print(f"{cfg.name} seed {tp.seed}: {n} demonstrations, held-out reward {reward:.3f}, share "
              f"{rows[-1]['share_of_gain']:.3f} ({rows[-1]['wall_s']:.0f} s)", flush=True)
    env.close()
    validation.close()
    return rows


def plot(summary: pd.DataFrame, refs: dict[str, float], cfg: AgentConfig, path: Path, yardstick: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    by_demos = "demo_episodes" in summary
    x = summary["demo_episodes" if by_demos else "env_steps"]
    ax.plot(x, summary["share_mean"], marker="o", label=f"{cfg.name}: mean over {int(summary['share_count'].max())} "
                                                          "seeds")
    ax.fill_between(x, summary["share_min"], summary["share_max"], alpha=0.25, label="min-max over seeds")
    lost = summary[summary["share_mean"].isna()]   # every seed's run diverged by then (a `diverged` row)
    if not lost.empty:
        ax.plot(lost["env_steps"], np.full(len(lost), min(0.0, float(summary["share_min"].min()))), "rx",
                markersize=9, label="diverged (parameters not finite)")
    ax.axhline(0.0, color="k", lw=0.8, label="stock")
    ax.axhline(share_of_gain(refs["tuned_heuristic"], refs["stock"], refs["yardstick"]), color="C2", ls="--",
               label="tuned heuristic")
    ax.axvline(cfg.imitation.episodes if by_demos else cfg.train.total_timesteps * cfg.train.action_repeat,
               color="grey", ls=":", label="shipped budget")
    ax.set_xscale("log")
    ax.set_xlabel("demonstrations (DP optima of training episodes)" if by_demos else "env steps (1 s each)")
    ax.set_ylabel(f"share of the {'DP optimum' if yardstick == 'optimum' else 'tuned heuristic'}'s gain over stock")
    ax.set_title(f"{cfg.task}: held-out learning curve")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(cfg: AgentConfig, *, seeds: list[int], scale: float, points: int, temps_c: list[float],
        cycles: list[str] | None, yardstick: str, out_dir: Path) -> dict[str, Path]:
    """Curves of one task config over seeds; writes the CSVs and the plot, returns their paths."""
    if yardstick not in YARDSTICKS:
        raise ConfigError(f"--yardstick {yardstick!r}: allowed {YARDSTICKS}")
    if scale < 1 or points < 1:
        raise ConfigError(f"--scale {scale!r} must be >= 1 and --points {points!r} >= 1")
    held_out = HeldOut.build(cfg, temps_c=temps_c, cycles=cycles)
    refs = reference_rewards(cfg.task, held_out, yardstick)
    rows = []
    one_seed = imitation_curve_one_seed if cfg.imitation is not None and not cfg.train.total_timesteps \
        else curve_one_seed
    for seed in seeds:
        rows += one_seed(replace(cfg, train=replace(cfg.train, seed=seed)), held_out, refs, scale=scale,
                         points=points)
    return write(cfg, rows, refs, yardstick=yardstick, out_dir=out_dir)


def recorded_rows(cfg: AgentConfig, agents_dir: Path, held_out: HeldOut, refs: dict[str, float]) -> list[dict]:
    """Curve rows from trained agents' metadata (`<agents_dir>/<name>_s*.json`, their `held_out_curve` recorded
    during training, scoring only). Their episodes must be `held_out`'s (same cycles, temperatures, env seed)."""
    import json

    paths = sorted(agents_dir.glob(f"{cfg.name}_s*.json"))
    if not paths:
        raise ConfigError(f"--from-agents {agents_dir}: no {cfg.name}_s*.json")
    rows = []
    for path in paths:
        meta = json.loads(path.read_text())
        rec = meta.get("held_out_curve")
        if not rec:
            raise ConfigError(f"{path}: no held_out_curve (train with [train].curve_temps_c set)")
        if rec["episodes"] != held_out.labels or rec["env_seed"] != held_out.env_seed:
            raise ConfigError(f"{path}: held_out_curve episodes {rec['episodes']} (env seed {rec['env_seed']}) are "
                              f"not the asked {held_out.labels} (env seed {held_out.env_seed}): give --temps/--cycles "
                              "as the run recorded them")
        budget, repeat = meta["config"]["train"]["total_timesteps"], meta["config"]["train"]["action_repeat"]
        if not budget:
            raise ConfigError(f"{path}: an imitation agent (no RL) records one held-out point, not a curve; its "
                              "curve is over demonstrations: run without --from-agents")
        for steps, reward in zip(rec["timesteps"], rec["mean_reward"], strict=True):
            rows.append({"task": cfg.task, "seed": meta["seed"], "decisions": int(steps),
                         "env_steps": int(steps) * repeat, "budget_frac": steps / budget,
                         "held_out_reward": reward,
                         "share_of_gain": share_of_gain(reward, refs["stock"], refs["yardstick"]),
                         "wall_s": float("nan")})
    return rows


def run_recorded(cfg: AgentConfig, agents_dir: Path, *, temps_c: list[float], cycles: list[str] | None,
                 yardstick: str, out_dir: Path) -> dict[str, Path]:
    """Curves from the held-out scores the training runs recorded (no training here); writes as `run`."""
    held_out = HeldOut.build(cfg, temps_c=temps_c, cycles=cycles)
    refs = reference_rewards(cfg.task, held_out, yardstick)
    return write(cfg, recorded_rows(cfg, agents_dir, held_out, refs), refs, yardstick=yardstick, out_dir=out_dir)


def write(cfg: AgentConfig, rows: list[dict], refs: dict[str, float], *, yardstick: str,
          out_dir: Path) -> dict[str, Path]:
    """The rows, their summary over seeds and the plot in `out_dir`; returns their paths."""
    frame = pd.DataFrame(rows)
    for name, value in refs.items():
        frame[f"{name}_reward"] = value
    frame["yardstick"] = yardstick
    summary = summarise(frame)
    out_dir.mkdir(exist_ok=True)
    paths = {"rows": out_dir / f"curves_{cfg.task}.csv", "summary": out_dir / f"curves_{cfg.task}_summary.csv",
             "plot": out_dir / f"curves_{cfg.task}.png"}
    frame.to_csv(paths["rows"], index=False)
    summary.to_csv(paths["summary"], index=False)
    plot(summary, refs, cfg, paths["plot"], yardstick)
    return paths


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"--temps {text!r}: expected numbers like -20,0,25") from None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ev_gym_agents.curves", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", choices=tasks.names(), required=True)
    parser.add_argument("--config", default=None, help="agent config (default <task>_ppo)")
    parser.add_argument("--seeds", default="0-2")
    parser.add_argument("--scale", type=float, default=10.0, help="train to this multiple of the shipped budget")
    parser.add_argument("--points", type=int, default=8, help="evaluations up to the shipped budget")
    parser.add_argument("--timesteps", type=int, default=None, help="override the budget ([train].total_timesteps)")
    parser.add_argument("--n-envs", type=int, default=None, help="override [train].n_envs")
    parser.add_argument("--temps", default="-20,0,25", help="held-out ambient temperatures, degC")
    parser.add_argument("--cycles", default=None, help="held-out cycles (default: the protocol's split)")
    parser.add_argument("--yardstick", default="optimum", choices=YARDSTICKS)
    parser.add_argument("--from-agents", type=Path, default=None, metavar="DIR",
                        help="no training: the curves the training runs recorded in DIR/<name>_s*.json "
                             "(held_out_curve; --temps/--cycles must be the recorded ones)")
    parser.add_argument("--out", type=Path, default=None,
                        help=f"output folder (default {DEFAULT_OUT} under the current directory, created with its "
                             "parents; a given folder is created, its parent must exist)")
    args = parser.parse_args(argv)
    try:
        cfg = load(args.config or f"{args.task}_ppo")
        overrides = {k: v for k, v in (("total_timesteps", args.timesteps), ("n_envs", args.n_envs)) if v is not None}
        cfg = replace(cfg, train=replace(cfg.train, **overrides))
        out_dir = check_dir("--out", args.out) if args.out is not None else default_dir(DEFAULT_OUT)
        cycles = args.cycles.split(",") if args.cycles else None
        if args.from_agents is not None:
            paths = run_recorded(cfg, args.from_agents, temps_c=_floats(args.temps), cycles=cycles,
                                 yardstick=args.yardstick, out_dir=out_dir)
        else:
            paths = run(cfg, seeds=parse_seeds(args.seeds), scale=args.scale, points=args.points,
                        temps_c=_floats(args.temps), cycles=cycles, yardstick=args.yardstick, out_dir=out_dir)
    except EvGymError as err:
        print(f"agents.curves: error: {err}", file=sys.stderr)
        return 2
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
