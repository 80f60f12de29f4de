"""RL Zoo (rl_zoo3) hyperparameters for EVColdCycle-v0: the shipped regen-blending PPO recipe.

    python -m rl_zoo3.train --algo ppo --env EVColdCycle-v0 --gym-packages ev_gym \\
        --conf-file ev_gym_agents.rl_zoo -n 100000 -f logs/

RL Zoo reads the module-level `hyperparams` dict (its "python package" config form). It is built from
configs/agents/regen_blend_ppo.toml, so the env keyword arguments (training cycles, temperatures, and the
task's reward weights from configs/benchmark.toml) and the PPO arguments are the ones `agents.train` uses;
nothing is retyped here, except the vector-env schedule: RL Zoo runs its own SB3 `make_vec_env` over `gym.make`
(each env in a Monitor), where the config's 512 envs x 32 steps (sized for the project vector env,
docs/training.md) would cost 512 Python envs, so RL Zoo gets the gym.make-path schedule the shipped regen agents
were trained with (`GYM_MAKE_SCHEDULE`, recorded in agents/trained/regen_blend-ppo_s*.json).
"""

from __future__ import annotations

from typing import Any

from .config import load

RECIPE = "regen_blend_ppo"
GYM_MAKE_SCHEDULE = {"n_envs": 4, "n_steps": 1024, "batch_size": 256, "n_epochs": 10}


def zoo_hyperparams(name: str = RECIPE) -> dict[str, Any]:
    """RL Zoo's per-env hyperparameter dict of a shipped agent config (PPO or SAC)."""
    cfg = load(name)
    algo_kwargs = {k: v for k, v in cfg.algo_kwargs.items() if k != "device"}  # RL Zoo's --device sets it
    return {"n_timesteps": cfg.train.total_timesteps, "env_kwargs": cfg.env_kwargs(), **algo_kwargs,
            **GYM_MAKE_SCHEDULE}


hyperparams = {"EVColdCycle-v0": zoo_hyperparams()}
