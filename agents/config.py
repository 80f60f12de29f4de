"""Agent configuration files (TOML): what to train, on which cycles, with which SB3 hyper-parameters.

A file has three parts, each mapped 1:1 onto the thing it configures, plus the shared evaluation protocol:

```toml
name = "preheat-ppo"        # agent name (directory under agents/trained/)
task = "preheat"            # env task: preheat | regen_blend | both | cabin | all
algo = "ppo"                # ppo | sac

[train]                     # TrainParams fields (this module)
total_timesteps = 100000
...

[env]                       # keyword arguments of gym.make("EVColdCycle-v0", ...) for TRAINING, on top of
cycle = "train"             # the task's table of configs/benchmark.toml (reward weights, initial SOC, ...)
ambient_temp_c = [-22.0, 25.0]

[ppo]                       # keyword arguments of stable_baselines3.PPO(...) ([sac] for SAC)
learning_rate = 3e-4
[ppo.policy_kwargs]
net_arch = [64, 64]

[imitation]                 # optional (ImitationParams, agents/imitation.py): before any RL, the policy is
episodes = 80               # fitted to the DP optimum's actions on training-cycle episodes; with
                            # [train].total_timesteps = 0 that fit is the agent
```

The HELD-OUT evaluation env (EvalCallback, the metadata's held_out_eval) is not in this file: it is the
evaluation protocol of `ev-gym benchmark`, `ev_gym.benchmark.protocol.load().held_out_env_kwargs(task)`
(configs/benchmark.toml), so agents are evaluated on exactly the objective the benchmark scores. An
[eval_env] table is an error saying so; keys of [env] override the protocol's for training only.

Unknown keys are a `ConfigError` naming the file and key: top level and [train] against this module,
[ppo]/[sac] against the SB3 constructor signature. [env] is passed to `gym.make`, whose env constructor
rejects unknown keywords itself. `task` is written into both envs.
"""

from __future__ import annotations

import dataclasses
import inspect
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ev_gym.benchmark.protocol import PROTOCOL_PATH
from ev_gym.benchmark.protocol import load as load_protocol
from ev_gym.config import resolve_toml
from ev_gym.envs import tasks
from ev_gym.errors import ConfigError
from ev_gym.resources import agent_configs_dir
from ev_gym.strict_tables import check_known_keys, dataclass_from_table

CONFIG_DIR = agent_configs_dir()
ALGOS = ("ppo", "sac")
TOP_LEVEL = ("name", "task", "algo", "train", "env", "imitation", *ALGOS)
# SB3 constructor arguments the training script sets itself.
RESERVED_ALGO_KEYS = ("env", "seed", "tensorboard_log", "verbose", "_init_setup_model")
# TOML has no None: these strings in an [algo] table mean None.
NONE_STRINGS = ("none", "None")


RESIDUAL_BASES = ("tuned-heuristic",)   # rules a residual agent can correct (agents/residual.py)


@dataclass(frozen=True, slots=True, kw_only=True)
class TrainParams:
    """The [train] table: run length, vector env, callbacks. Steps are agent decisions summed over envs
    (= env steps unless action_repeat > 1)."""

    total_timesteps: int = 100_000      # env steps in total
    seed: int = 0                       # SB3 / torch / env seed
    n_envs: int = 2                     # parallel training envs
    vec_env: str = "auto"               # "auto" = "project" (ev_gym.make_vec, action repeat in its compiled step);
    #                                     "sb3": make_vec_env over gym.make + the ActionRepeat wrapper (the old path)
    subproc: bool = False               # sb3 only: SubprocVecEnv instead of DummyVecEnv
    parallel_env: bool = False          # project only: the vector env steps its sub-envs on every core (numba
    #                                     prange); each sub-env's numbers are the serial env's, so is the training
    eval_freq: int = 10_000             # env steps between held-out evaluations (0 = none)
    n_eval_episodes: int = 4            # episodes per held-out evaluation
    checkpoint_freq: int = 0            # env steps between checkpoints (0 = only the final model)
    action_repeat: int = 1              # training only: each decision held for this many env steps
    torch_threads: int = 1              # torch.set_num_threads while training (small nets: 1 is fastest)
    normalize_reward: bool = False      # training only: SB3 VecNormalize(norm_obs=False, norm_reward=True)
    # Best-checkpoint selection on a VALIDATION set drawn from the TRAINING cycles (never the held-out ones):
    # every `val_freq` decisions, one deterministic episode per (training cycle, val_temps_c) at initial SOC
    # `val_initial_soc`; the model with the best mean reward is shipped (0 = ship the final model).
    val_freq: int = 0
    val_temps_c: tuple[float, ...] = (-20.0, -10.0, 0.0, 10.0, 25.0)
    val_initial_soc: float = 0.7
    # The learning curve, scoring only: at every validation evaluation and for the final model the policy is also
    # scored on the held-out cycles x `curve_temps_c` (agents/held_out.py); never used to select (() = none).
    curve_temps_c: tuple[float, ...] = ()
    # Residual agent (agents/residual.py): "" = plain agent; "tuned-heuristic" = the learned action is a correction
    # to the benchmark's tuned heuristic, env action = clip(heuristic + residual_scale x agent, -1, 1).
    residual_on: str = ""              # "" or one of RESIDUAL_BASES
    residual_scale: float = 2.0
    residual_penalty: float = 0.0      # training reward - residual_penalty x sum(agent action^2) per decision
    # Critic warm-up (agents/residual.py, CriticWarmup): for the first `critic_warmup` decisions only the value
    # function learns (0 = none).
    critic_warmup: int = 0
    # Observation entries the agent is not shown (agents/hidden_observations.py: read as 0 in training, in the DP
    # demonstrations and wherever the agent acts); names of ev_gym.envs.observation.OBS_NAMES.
    hide_observations: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if int(self.total_timesteps) < 0:
            raise ConfigError(f"[train].total_timesteps = {self.total_timesteps!r}: must be >= 0 (0 only with an "
                              "[imitation] table: the fit to the DP optimum is the agent)")
        for key in ("n_envs", "n_eval_episodes", "action_repeat", "torch_threads"):
            if int(getattr(self, key)) < 1:
                raise ConfigError(f"[train].{key} = {getattr(self, key)!r}: must be >= 1")
        object.__setattr__(self, "val_temps_c", tuple(float(x) for x in self.val_temps_c))
        object.__setattr__(self, "curve_temps_c", tuple(float(x) for x in self.curve_temps_c))
        if isinstance(self.hide_observations, str):
            raise ConfigError(f"[train].hide_observations = {self.hide_observations!r}: must be a list of names")
        object.__setattr__(self, "hide_observations", tuple(self.hide_observations))
        if self.hide_observations:
            from .hidden_observations import hidden_indices

            hidden_indices(self.hide_observations)   # every name an observation entry, none twice
        if self.residual_on not in ("", *RESIDUAL_BASES):
            raise ConfigError(f"[train].residual_on = {self.residual_on!r}: allowed '' (a plain agent) or one of "
                              f"{list(RESIDUAL_BASES)}")
        if not (isinstance(self.residual_scale, int | float) and 0.0 < float(self.residual_scale) <= 2.0):
            raise ConfigError(f"[train].residual_scale = {self.residual_scale!r}: must be in (0, 2]")
        if not (isinstance(self.residual_penalty, int | float) and 0.0 <= float(self.residual_penalty) < 10.0):
            raise ConfigError(f"[train].residual_penalty = {self.residual_penalty!r}: must be in [0, 10)")
        if not self.val_temps_c:
            raise ConfigError("[train].val_temps_c: needs at least one temperature")
        if not 0.0 < float(self.val_initial_soc) <= 1.0:
            raise ConfigError(f"[train].val_initial_soc = {self.val_initial_soc!r}: must be in (0, 1]")
        for key in ("eval_freq", "checkpoint_freq", "val_freq", "critic_warmup"):
            if int(getattr(self, key)) < 0:
                raise ConfigError(f"[train].{key} = {getattr(self, key)!r}: must be >= 0")
        if self.vec_env not in ("auto", "project", "sb3"):
            raise ConfigError(f"[train].vec_env = {self.vec_env!r}: allowed 'auto', 'project', 'sb3'")
        if not isinstance(self.parallel_env, bool):
            raise ConfigError(f"[train].parallel_env = {self.parallel_env!r}: allowed true, false")
        if self.parallel_env and self.vec_env == "sb3":
            raise ConfigError("[train].parallel_env = true needs vec_env = 'project' (the sb3 path steps gym.make "
                              "envs one by one)")


IMITATION_SOURCES = ("dp-optimum",)   # experts an [imitation] table can clone (agents/imitation.py)


@dataclass(frozen=True, slots=True, kw_only=True)
class ImitationParams:
    """The [imitation] table: behaviour cloning of the hindsight DP optimum before any RL (agents/imitation.py).
    Demonstrations are training-cycle episodes only; the fit is selected on the validation episodes."""

    source: str = "dp-optimum"         # one of IMITATION_SOURCES
    episodes: int = 80                 # demonstration episodes (each one DP solve, ~0.3-5 s)
    epochs: int = 30                   # passes over the (observation, action) pairs
    batch_size: int = 2048             # pairs per gradient step
    learning_rate: float = 1e-3        # Adam step size
    eval_every_epochs: int = 6         # validation score every this many epochs (and after the last)
    bound_target: float = 1.25         # a DP action at a bound (+-1: heater off, full regen) is fitted at +-this,
    #                                    so the policy's mean, clipped to the action space, is exactly the bound

    def __post_init__(self) -> None:
        if self.source not in IMITATION_SOURCES:
            raise ConfigError(f"[imitation].source = {self.source!r}: allowed {list(IMITATION_SOURCES)}")
        for key in ("episodes", "epochs", "batch_size", "eval_every_epochs"):
            value = getattr(self, key)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"[imitation].{key} = {value!r}: must be an integer >= 1")
        if not (isinstance(self.learning_rate, int | float) and 0.0 < float(self.learning_rate) < 1.0):
            raise ConfigError(f"[imitation].learning_rate = {self.learning_rate!r}: must be in (0, 1)")
        if not (isinstance(self.bound_target, int | float) and 1.0 <= float(self.bound_target) <= 2.0):
            raise ConfigError(f"[imitation].bound_target = {self.bound_target!r}: must be in [1, 2]")


@dataclass(frozen=True, slots=True, kw_only=True)
class AgentConfig:
    """A whole agent file; `algo_kwargs` go to the SB3 constructor unchanged (after None mapping). `env` is the
    protocol's task settings updated with the file's [env]; `eval_env` the protocol's held-out settings."""

    name: str
    task: str
    algo: str
    train: TrainParams = field(default_factory=TrainParams)
    env: dict[str, Any] = field(default_factory=dict)
    eval_env: dict[str, Any] = field(default_factory=dict)
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    imitation: ImitationParams | None = None   # the [imitation] table, None without one
    source: str = "<dict>"
    protocol_source: str = ""           # the benchmark config the env tables came from

    def env_kwargs(self, *, held_out: bool = False) -> dict[str, Any]:
        """gym.make keyword arguments (training or held-out), with the task filled in."""
        return {**(self.eval_env if held_out else self.env), "task": self.task}

    def to_dict(self) -> dict[str, Any]:
        """The file's content as plain data (for the metadata json shipped beside an agent)."""
        return {"name": self.name, "task": self.task, "algo": self.algo,
                "train": dataclasses.asdict(self.train), "env": dict(self.env),
                "eval_env": dict(self.eval_env), self.algo: dict(self.algo_kwargs),
                **({"imitation": dataclasses.asdict(self.imitation)} if self.imitation else {})}


def algo_class(algo: str):
    """The SB3 class of an algorithm name."""
    from stable_baselines3 import PPO, SAC

    if algo not in ALGOS:
        raise ConfigError(f"algo = {algo!r}: allowed {ALGOS}")
    return {"ppo": PPO, "sac": SAC}[algo]


def _none_mapped(value: Any) -> Any:
    if isinstance(value, str) and value in NONE_STRINGS:
        return None
    if isinstance(value, dict):
        return {k: _none_mapped(v) for k, v in value.items()}
    return value


def _check_algo_kwargs(algo: str, kwargs: dict[str, Any], origin: str) -> None:
    allowed = [p for p in inspect.signature(algo_class(algo).__init__).parameters if p != "self"]
    for key in kwargs:
        if key in RESERVED_ALGO_KEYS:
            raise ConfigError(f"{origin}: [{algo}].{key} is set by agents.train, not in the config")
        if key not in allowed:
            raise ConfigError(f"{origin}: unknown key [{algo}].{key}; allowed: "
                              f"{[k for k in allowed if k not in RESERVED_ALGO_KEYS]}")


def config_from_dict(data: dict[str, Any], *, origin: str = "<dict>") -> AgentConfig:
    """Validate nested dicts (a parsed TOML file) into an `AgentConfig`."""
    if "eval_env" in data:
        raise ConfigError(f"{origin}: [eval_env]: the held-out evaluation env is the benchmark protocol "
                          f"({PROTOCOL_PATH}, [tasks.<task>]), shared with ev-gym benchmark; remove the table")
    check_known_keys(data, TOP_LEVEL, origin=origin, label="")
    for key in ("name", "task", "algo"):
        if key not in data:
            raise ConfigError(f"{origin}: missing top-level key {key!r}")
    task, algo = data["task"], data["algo"]
    if task not in tasks.names():
        raise ConfigError(f"{origin}: task = {task!r}; allowed {tasks.names()}")
    if algo not in ALGOS:
        raise ConfigError(f"{origin}: algo = {algo!r}; allowed {ALGOS}")
    other = [a for a in ALGOS if a != algo and a in data]
    if other:
        raise ConfigError(f"{origin}: table [{other[0]}] given but algo = {algo!r}")
    train = dataclass_from_table(TrainParams, data.get("train", {}), origin=origin, label="[train]")
    imitation = (dataclass_from_table(ImitationParams, data["imitation"], origin=origin, label="[imitation]")
                 if "imitation" in data else None)
    if imitation is not None and algo != "ppo":
        raise ConfigError(f"{origin}: [imitation] clones into a PPO policy; algo = {algo!r}")
    if imitation is not None and train.residual_on:
        raise ConfigError(f"{origin}: [imitation] fits env actions, a residual agent outputs corrections to "
                          f"[train].residual_on = {train.residual_on!r}: use one or the other")
    if imitation is None and train.total_timesteps == 0:
        raise ConfigError(f"{origin}: [train].total_timesteps = 0 trains nothing without an [imitation] table")
    algo_kwargs = _none_mapped(dict(data.get(algo, {})))
    _check_algo_kwargs(algo, algo_kwargs, origin)
    if "task" in data.get("env", {}):
        raise ConfigError(f"{origin}: [env].task: set the task once, at the top level")
    protocol = load_protocol()
    env = {k: v for k, v in protocol.env_kwargs(task).items() if k != "task"}
    eval_env = {k: v for k, v in protocol.held_out_env_kwargs(task).items() if k != "task"}
    return AgentConfig(name=str(data["name"]), task=task, algo=algo, train=train,
                       env={**env, **data.get("env", {})}, eval_env=eval_env, algo_kwargs=algo_kwargs,
                       imitation=imitation, source=origin, protocol_source=protocol.source)


def available() -> list[str]:
    """Names of the shipped agent configs (configs/agents/*.toml)."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.toml"))


def resolve(name_or_path: str | Path) -> Path:
    """A config path from a path or a shipped config name."""
    return resolve_toml(name_or_path, CONFIG_DIR, kind="agent config")


def load(name_or_path: str | Path) -> AgentConfig:
    """Read and validate an agent config file (path or shipped name)."""
    path = resolve(name_or_path)
    with path.open("rb") as fh:
        try:
            data = tomllib.load(fh)
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{path}: {err}") from err
    return config_from_dict(data, origin=str(path))


def default_config_name(task: str, algo: str) -> str:
    """Shipped config name for a task/algorithm pair, e.g. preheat_ppo."""
    return f"{task}_{algo}"
