"""Training throughput: SB3 PPO on the shipped agent config beside the configuration trained with before and a
faster schedule, same task, same network, same action repeat, in one run, and the floor (the env alone).

    python benchmarks/bench_train.py [--task all] [--decisions-before 4096] [--decisions-after 131072]
    python benchmarks/bench_train.py --validation [--task all]     # one validation evaluation, before vs after

"before": `vec_env = "sb3"` (SB3 DummyVecEnv over 8 `gym.make` envs, each in Monitor and the
`agents.wrappers.ActionRepeat` wrapper), n_steps 256, batch 256, 10 epochs (agents/trained/<task>-ppo_s0.json
records it). "after": configs/agents/<task>_ppo.toml as shipped (the project vector env with action repeat in
its compiled step, over agents/sb3_vec_env.py), whose schedule may be chosen for what it learns in the
10-minute budget rather than for speed. "fast": the shipped config on the throughput schedule, 512 envs x
n_steps 16, batch 1024 x 2 epochs (all_ppo.toml before its v4 retrain, docs/training.md). "1 epoch": "fast"
with one epoch of minibatches of 4096 (the fastest schedule tried: faster, but it learns less; docs/training.md
"Schedule check"). "par env": "fast" with `parallel_env = true` (the vector env's sub-envs on every core; the
same numbers, tested);
"par+torch": that and torch on every core (`torch_threads` = CPUs): what the machine's cores give the shipped
schedule (measure it on an idle machine: on a busy one threads contend). All others: one torch thread, reward
normalisation as configured, no evaluation callbacks (training cycles only: rollout + update). A
decision is one agent action (SB3's timestep); env steps = decisions x action_repeat.

Per configuration the time of PPO's update (`model.train`) is measured separately; the rest is the rollout (env,
policy forward, SB3's buffer and bookkeeping). "env alone" steps the same vector env (same n_envs, action repeat)
with fixed actions and no trainer: its decisions/s over "before" is the ratio no trainer can exceed on this
machine. `--validation` instead times one best-checkpoint validation evaluation of the shipped agent
(<task>-ppo_s0) on the config's validation episodes: before, SB3's `evaluate_policy` over a DummyVecEnv of one
`gym.make` env per episode (the previous EvalCallback); after, `agents.validation.VectorValidation` (one vector
env). Not a test: the figures depend on the machine and its load (printed).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import replace

import numpy as np

from ev_gym_agents.config import AgentConfig, load
from ev_gym_agents.train import build_model, training_env

# The schedule the shipped agents were trained with (agents/trained/*-ppo_s*.json, "config"): everything else
# (network, gamma, learning rate, action repeat, env) is the shipped config's.
BEFORE_TRAIN = {"vec_env": "sb3", "n_envs": 8}
BEFORE_PPO = {"n_steps": 256, "batch_size": 256, "n_epochs": 10}
# The throughput schedule: many envs, short rollouts per env, two passes in minibatches of 1024.
FAST_TRAIN = {"n_envs": 512}
FAST_PPO = {"n_steps": 16, "batch_size": 1024, "n_epochs": 2}
# The schedule lever at its fastest: one pass over the rollout in large minibatches.
ONE_EPOCH_PPO = {**FAST_PPO, "batch_size": 4096, "n_epochs": 1}


def with_schedule(cfg: AgentConfig, train: dict, ppo: dict) -> AgentConfig:
    """The shipped config with another vector env / rollout / minibatch schedule."""
    return replace(cfg, train=replace(cfg.train, **train), algo_kwargs={**cfg.algo_kwargs, **ppo})


def measure(cfg: AgentConfig, decisions: int) -> tuple[float, float]:
    """(decisions per wall second, share of the time in PPO's update) of `model.learn(decisions)` after a
    one-rollout warm-up (numba, torch)."""
    tp = cfg.train
    env, _ = training_env(cfg)
    model = build_model(cfg, env, seed=tp.seed)
    rollout = tp.n_envs * int(cfg.algo_kwargs["n_steps"])
    model.learn(total_timesteps=rollout)
    update_s = [0.0]
    update = model.train

    def timed_update() -> None:
        t0 = time.perf_counter()
        update()
        update_s[0] += time.perf_counter() - t0

    model.train = timed_update
    start = time.perf_counter()
    model.learn(total_timesteps=max(decisions, rollout), reset_num_timesteps=False)
    wall_s = time.perf_counter() - start
    done = model.num_timesteps - rollout
    env.close()
    return done / wall_s, update_s[0] / wall_s


def env_alone(cfg: AgentConfig, decisions: int) -> float:
    """Decisions per wall second of the training vector env stepped alone (fixed actions, no trainer)."""
    from ev_gym import make_vec

    tp = cfg.train
    venv = make_vec(tp.n_envs, action_repeat=tp.action_repeat, parallel=tp.parallel_env, **cfg.env_kwargs())
    venv.reset(seed=tp.seed)
    actions = np.zeros((tp.n_envs, venv.single_action_space.shape[0]), dtype=np.float32)
    venv.step(actions)
    calls = max(decisions // tp.n_envs, 1)
    start = time.perf_counter()
    for _ in range(calls):
        venv.step(actions)
    return calls * tp.n_envs / (time.perf_counter() - start)


def validation_seconds(cfg: AgentConfig) -> tuple[float, float, int]:
    """(before s, after s, episodes) of one validation evaluation of the shipped <task>-ppo_s0 agent."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from ev_gym_agents.envs import ENV_ID
    from ev_gym_agents.trained import TRAINED_DIR
    from ev_gym_agents.validation import VectorValidation, validation_episodes

    torch.set_num_threads(cfg.train.torch_threads)   # as in training (more threads only contend on a busy machine)
    model = PPO.load(TRAINED_DIR / f"{cfg.task}-ppo_s0.zip", device="cpu")
    episodes = validation_episodes(cfg)
    dummy = DummyVecEnv([lambda kw=kw: Monitor(gym.make(ENV_ID, **kw)) for kw in episodes])
    start = time.perf_counter()
    evaluate_policy(model, dummy, n_eval_episodes=len(episodes), deterministic=True)
    before_s = time.perf_counter() - start
    validation = VectorValidation(cfg)
    validation.rewards(model)   # compile the reset_to loop
    start = time.perf_counter()
    validation.rewards(model)
    return before_s, time.perf_counter() - start, len(episodes)


def schedule(cfg: AgentConfig) -> str:
    a = cfg.algo_kwargs
    return (f"{cfg.train.vec_env}, {cfg.train.n_envs} envs x n_steps {a['n_steps']}, batch {a['batch_size']}, "
            f"{a['n_epochs']} epochs")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="all", help="agent config <task>_ppo (default all)")
    parser.add_argument("--decisions-before", type=int, default=4096)
    parser.add_argument("--decisions-after", type=int, default=131072)
    parser.add_argument("--validation", action="store_true", help="time one validation evaluation instead")
    args = parser.parse_args(argv)
    after = load(f"{args.task}_ppo")
    if args.validation:
        before_s, after_s, n = validation_seconds(after)
        print(f"validation, {n} episodes of {args.task}, load {os.getloadavg()[0]:.2f}: before (DummyVecEnv of "
              f"gym.make envs) {before_s:.1f} s, after (one vector env) {after_s:.1f} s, {before_s / after_s:.1f}x")
        return
    before = with_schedule(after, BEFORE_TRAIN, BEFORE_PPO)
    fast = with_schedule(after, FAST_TRAIN, FAST_PPO)
    one_epoch = with_schedule(after, FAST_TRAIN, ONE_EPOCH_PPO)
    par_env = with_schedule(after, {**FAST_TRAIN, "parallel_env": True}, FAST_PPO)
    par_torch = with_schedule(after, {**FAST_TRAIN, "parallel_env": True, "torch_threads": os.cpu_count() or 1},
                              FAST_PPO)
    repeat = after.train.action_repeat
    print(f"task {args.task}, net {after.algo_kwargs.get('policy_kwargs', {}).get('net_arch')}, action repeat "
          f"{repeat}, torch threads {after.train.torch_threads}; {os.cpu_count()} CPUs, load "
          f"{os.getloadavg()[0]:.2f} (1 min) before the run, {platform.processor() or platform.machine()}")
    rates = {}
    runs = (("before", before, args.decisions_before), ("after", after, args.decisions_after),
            ("fast", fast, args.decisions_after), ("1 epoch", one_epoch, args.decisions_after),
            ("par env", par_env, args.decisions_after),
            ("par+torch", par_torch, args.decisions_after))
    for label, cfg, n in runs:
        rate, update_frac = measure(cfg, n)
        rates[label] = rate
        print(f"{label:>10}: {rate:10,.0f} decisions/s  {rate * repeat:12,.0f} env steps/s  {1e6 / rate:7.1f} us per "
              f"decision, {update_frac:4.0%} in PPO's update   ({schedule(cfg)})", flush=True)
    floor = env_alone(fast, args.decisions_after)
    print(f"{'env alone':>10}: {floor:10,.0f} decisions/s  {floor * repeat:12,.0f} env steps/s  {1e6 / floor:7.1f} us "
          f"per decision (vector env, {fast.train.n_envs} envs, no trainer)")
    floor_par = env_alone(par_env, args.decisions_after)
    print(f"{'env par':>10}: {floor_par:10,.0f} decisions/s  {floor_par * repeat:12,.0f} env steps/s  "
          f"{1e6 / floor_par:7.1f} us per decision (the parallel vector env alone, {fast.train.n_envs} envs)")
    print(f"     ratio: after / before {rates['after'] / rates['before']:.1f}x, fast / before "
          f"{rates['fast'] / rates['before']:.1f}x, 1 epoch / before "
          f"{rates['1 epoch'] / rates['before']:.1f}x, par env {rates['par env'] / rates['before']:.1f}x, "
          f"par+torch {rates['par+torch'] / rates['before']:.1f}x "
          f"decisions/s (env steps/s the same ratio at equal action repeat); "
          f"env alone / before {floor / rates['before']:.1f}x (no trainer exceeds it); "
          f"SB3 + torch per decision (fast): {1e6 / rates['fast'] - 1e6 / floor:.1f} us; load "
          f"{os.getloadavg()[0]:.2f} (1 min) after the run")


if __name__ == "__main__":
    main()
