"""Experiment (not a shipped policy): the current-cap regen rule fed with the env's exact observations 16-18.

    ev-gym benchmark --out benchmark_results && python benchmarks/regen_informed_cap.py

share = min(1, c x plating_free_charge_current_a / full_regen_charge_current_a): the shipped tuned heuristic's
rule, but with the exact full-regen current the agent observes instead of the heuristic's m a v / 355 V
estimate. c is tuned on the TRAINING split (training cycles at -20..20 degC, env seeds 500, 501, as
ev_gym.benchmark.heuristic_tuning), then the rule runs on the held-out grid with the benchmark's env seeds 1000..1004
and is compared, paired by seed, with regen_blend-ppo from benchmark_results/rows.csv (docs/benchmark.md).
"""
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np
import pandas as pd


class InformedCap:
    def __init__(self, c): self.c = c
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        from ev_gym.envs.env import decode_observation
        d = decode_observation(obs)
        full, allowed = d["full_regen_charge_current_a"], d["plating_free_charge_current_a"]
        share = 1.0 if full <= self.c * allowed else self.c * allowed / full
        return np.asarray([2 * share - 1], dtype=np.float32), None

def score(args):
    c, cycle, temp, seed = args
    from ev_gym.benchmark.episodes import make_env, run_episode
    from ev_gym.benchmark.protocol import task_env_kwargs
    env = make_env({**task_env_kwargs("regen_blend"), "cycle": cycle, "ambient_temp_c": temp})
    m, _ = run_episode(InformedCap(c), env, seed=seed)
    return {"c": c, "cycle": cycle, "ambient_temp_c": temp, "seed": seed, "episode_reward": m["episode_reward"],
            "plating": m["plating_metric_as"], "whkm": m["battery_wh_per_km"]}

if __name__ == "__main__":
    grid = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0)
    train = [(c, cy, t, 500 + s) for c in grid for cy in ("udds", "hwfet", "wltc3b", "nedc")
             for t in (-20.0, -10.0, 0.0, 10.0, 20.0) for s in range(2)]
    with ProcessPoolExecutor(2, mp_context=get_context("spawn")) as pool:
        tr = pd.DataFrame(list(pool.map(score, train, chunksize=8)))
        means = tr.groupby("c")["episode_reward"].mean()
        print(means.round(4).to_string())
        best = float(means.idxmax())
        print("best c on TRAINING split:", best)
        test = [(best, cy, t, 1000 + s) for cy in ("us06", "cadc_urban", "munich_urban")
                for t in (-20.0, -10.0, 0.0, 10.0, 25.0) for s in range(5)]
        te = pd.DataFrame(list(pool.map(score, test, chunksize=4)))
    rows = pd.read_csv("benchmark_results/rows.csv")
    ppo = rows[(rows.task == "regen_blend") & (rows.policy == "regen_blend-ppo")]
    te["seed_i"] = te.seed - 1000
    m = te.merge(ppo, left_on=["cycle", "ambient_temp_c", "seed_i"], right_on=["cycle", "ambient_temp_c", "seed"])
    from scipy import stats

    counts = {"better": 0, "n.s.": 0, "worse": 0}
    for (cy, t), g in m.groupby(["cycle", "ambient_temp_c"]):
        d = (g.episode_reward_y - g.episode_reward_x).to_numpy()
        half = stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d)) if d.std() > 0 else 0.0
        v = "better" if d.mean() - half > 0 else "worse" if d.mean() + half < 0 else "n.s."
        counts[v] += 1
        print(cy, t, f"ppo - informed cap: {d.mean():.3f} [{d.mean()-half:.3f}, {d.mean()+half:.3f}] {v}")
    print("ppo vs informed cap:", counts)
