"""Benchmark policy names -> objects with an SB3-style `predict`.

Built-in names (run on every benchmarked task they apply to, `builtin_applies`):

| name                 | what                                                                             |
|----------------------|----------------------------------------------------------------------------------|
| `baseline`           | `ev_gym.envs.policies.StockPolicy(task)`: the stock controls (full regen, heater |
|                      | off; cabin tasks: the stock climate controller while driving, no pre-conditioning) |
| `thermostat`         | `ev_gym.envs.policies.ThermostatPolicy(task)`, default threshold (preheat, both) |
| `precondition-20min` | `ev_gym.envs.policies.PreconditionPolicy(task, 20)`: the stock climate controller |
|                      | from 20 min before departure (grid), then driving (cabin, all)                   |
| `tuned-heuristic`    | reference heuristic with its parameters tuned on the TRAINING split (references.py) |
| `open-loop-bound`    | best open-loop schedule on a coarse grid, searched per episode (references.py)   |

Any other name is a trained agent in agents/trained/ (e.g. `preheat-ppo`); its task comes from its metadata,
and benchmark seed i uses its i-th training seed (cycling when fewer were shipped).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from ev_gym.errors import ConfigError

BUILTIN = ("baseline", "thermostat", "precondition-20min", "tuned-heuristic", "open-loop-bound")
PRECONDITION = "precondition-20min"
PRECONDITION_MIN = 20.0
HEURISTIC = "tuned-heuristic"
BOUND = "open-loop-bound"


def builtin_policy(name: str, task: str, tuned: dict | None = None):
    """A built-in policy object (not the bound, which is a search, see run.run_job)."""
    from ev_gym.benchmark.references import tuned_heuristic

    if name == "baseline":
        from ev_gym.envs.policies import StockPolicy

        return StockPolicy(task)
    if name == "thermostat":
        from ev_gym.envs.policies import ThermostatPolicy

        return ThermostatPolicy(task)
    if name == PRECONDITION:
        from ev_gym.envs.policies import PreconditionPolicy

        return PreconditionPolicy(task, PRECONDITION_MIN)
    if name == HEURISTIC:
        return tuned_heuristic(task, tuned)
    raise ConfigError(f"no built-in policy {name!r}; built-ins: {BUILTIN}")


def builtin_applies(name: str, task: str) -> bool:
    """Whether a built-in runs on a task: the thermostat needs a battery heater, the pre-conditioning rule a
    cabin heater action."""
    from ev_gym.envs.env import CABIN_TASKS

    if name == "thermostat":
        return task in ("preheat", "both")
    if name == PRECONDITION:
        return task in CABIN_TASKS
    return True


def learned_agents(directory: str | None = None) -> dict:
    """Trained agents on disk (default agents/trained), by name; empty when agents/ is not importable."""
    try:
        from agents.trained import TRAINED_DIR, find
    except ImportError:
        return {}
    return find(Path(directory) if directory else TRAINED_DIR)


def learned_task(name: str, directory: str | None = None) -> str:
    """The task a trained agent was trained for."""
    agents = learned_agents(directory)
    if name not in agents:
        raise ConfigError(f"unknown policy {name!r}: not a built-in {BUILTIN} and no trained agent of that name "
                          f"in {directory or 'agents/trained'} (found {sorted(agents)})")
    return agents[name][0].task


@lru_cache(maxsize=32)
def learned_policy(name: str, seed_index: int, directory: str | None = None):
    """The SB3 model for benchmark seed `seed_index` (training seed cycles through the shipped ones)."""
    agents = learned_agents(directory)[name]
    return agents[seed_index % len(agents)].load()


def learned_seed(name: str, seed_index: int, directory: str | None = None) -> int:
    agents = learned_agents(directory)[name]
    return agents[seed_index % len(agents)].seed
