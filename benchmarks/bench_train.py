"""Training throughput: SB3 PPO on the shipped agent config beside the configuration the agents were trained with
before the vector env had action repeat, same task, same network, same action repeat, in one run.

    python benchmarks/bench_train.py [--task all] [--decisions-before 4096] [--decisions-after 131072]

"before": `vec_env = "sb3"` (SB3 DummyVecEnv over 8 `gym.make` envs, each in Monitor and the
`agents.wrappers.ActionRepeat` wrapper), n_steps 256, batch 256, 10 epochs (agents/trained/<task>-ppo_s0.json
records it). "after": configs/agents/<task>_ppo.toml as shipped (the project vector env with action repeat in its
compiled step, over agents/sb3_vec_env.py). Both: one torch thread, reward normalisation as configured, no
evaluation callbacks (training cycles only: rollout + update). A decision is one agent action (SB3's timestep);
env steps = decisions x action_repeat. Not a test: the figures depend on the machine and its load (printed).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import replace

from ev_gym_agents.config import AgentConfig, load
from ev_gym_agents.train import build_model, training_env

# The schedule the shipped agents were trained with (agents/trained/*-ppo_s*.json, "config"): everything else
# (network, gamma, learning rate, action repeat, env) is the shipped config's.
BEFORE_TRAIN = {"vec_env": "sb3", "n_envs": 8}
BEFORE_PPO = {"n_steps": 256, "batch_size": 256, "n_epochs": 10}


def before_config(cfg: AgentConfig) -> AgentConfig:
    """The shipped config with the schedule of the agents trained before (BEFORE_TRAIN, BEFORE_PPO)."""
    return replace(cfg, train=replace(cfg.train, **BEFORE_TRAIN), algo_kwargs={**cfg.algo_kwargs, **BEFORE_PPO})


def decisions_per_s(cfg: AgentConfig, decisions: int) -> float:
    """Decisions per wall second of `model.learn(decisions)` after a one-rollout warm-up (numba, torch)."""
    tp = cfg.train
    env, _ = training_env(cfg)
    model = build_model(cfg, env, seed=tp.seed)
    rollout = tp.n_envs * int(cfg.algo_kwargs["n_steps"])
    model.learn(total_timesteps=rollout)
    start = time.perf_counter()
    model.learn(total_timesteps=max(decisions, rollout), reset_num_timesteps=False)
    wall_s = time.perf_counter() - start
    done = model.num_timesteps - rollout
    env.close()
    return done / wall_s


def schedule(cfg: AgentConfig) -> str:
    a = cfg.algo_kwargs
    return (f"{cfg.train.vec_env}, {cfg.train.n_envs} envs x n_steps {a['n_steps']}, batch {a['batch_size']}, "
            f"{a['n_epochs']} epochs")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="all", help="agent config <task>_ppo (default all)")
    parser.add_argument("--decisions-before", type=int, default=4096)
    parser.add_argument("--decisions-after", type=int, default=131072)
    args = parser.parse_args(argv)
    after = load(f"{args.task}_ppo")
    before = before_config(after)
    print(f"task {args.task}, net {after.algo_kwargs.get('policy_kwargs', {}).get('net_arch')}, action repeat "
          f"{after.train.action_repeat}, torch threads {after.train.torch_threads}; {os.cpu_count()} CPUs, load "
          f"{os.getloadavg()[0]:.2f} (1 min) before the run, {platform.processor() or platform.machine()}")
    rows = []
    for label, cfg, n in (("before", before, args.decisions_before), ("after", after, args.decisions_after)):
        rate = decisions_per_s(cfg, n)
        rows.append((label, cfg, rate))
        print(f"{label:>6}: {rate:10,.0f} decisions/s  {rate * cfg.train.action_repeat:12,.0f} env steps/s   "
              f"({schedule(cfg)})", flush=True)
    ratio = rows[1][2] / rows[0][2]
    print(f" ratio: {ratio:10.1f}x decisions/s (after / before; env steps/s the same ratio at equal action repeat); "
          f"load {os.getloadavg()[0]:.2f} (1 min) after the run")


if __name__ == "__main__":
    main()
