"""Load an SB3 agent zip as data, never as code: nothing pickled in the file is unpickled.

An SB3 zip holds a JSON `data` file, whose non-JSON fields (policy class, spaces, schedules, rollout state) are
cloudpickled, and `.pth` tensors. `cls.load` would unpickle those fields, running whatever a file from
someone else carries. Here every pickled field is replaced through SB3's own `custom_objects` before SB3 reads
it: the policy class by the algorithm's `MlpPolicy` (the recorded class must be SB3's own) or by the project's
`BoundedMeanPolicy` (recorded from its module, agents/bounded_policy.py), the observation and
action spaces rebuilt from the task's env (the recorded shapes, read from the JSON text, must fit), schedules
from their JSON text (a constant by its value, SB3's LinearSchedule rebuilt from its numbers), the rollout state
(last observations, episode buffers, buffer classes) by None. A pickled field of any other name, or one that
does not fit, is refused with a ConfigError naming the field (the caller names the file). The tensors are read
by SB3 with `torch.load(weights_only=True)`, which unpickles tensors and plain containers only. A model loaded
this way predicts; it is not set up to resume training (its rollout state is gone).
"""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ev_gym.errors import ConfigError

SERIALIZED = ":serialized:"
# rollout state and buffer classes: not needed to predict, SB3's defaults when None
RUNTIME_FIELDS = frozenset({"_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer",
                            "ep_success_buffer", "rollout_buffer_class", "replay_buffer_class", "action_noise"})
SCHEDULE_FIELDS = frozenset({"lr_schedule", "clip_range", "clip_range_vf"})
_CONSTANT = re.compile(r"^ConstantSchedule\(val=(?P<val>[-+0-9.eE]+)\)$")
_NUM = r"[-+0-9.eE]+"
_LINEAR = re.compile(rf"^LinearSchedule\(start=(?P<start>{_NUM}), end=(?P<end>{_NUM}), "
                     rf"end_fraction=(?P<frac>{_NUM})\)$")
_LINEAR_TYPE = "<class 'stable_baselines3.common.utils.LinearSchedule'>"


def pickled_fields(zip_path: Path) -> dict[str, dict]:
    """The fields of the zip's `data` JSON that SB3 would unpickle (name -> the JSON item, read as text)."""
    try:
        with zipfile.ZipFile(zip_path) as archive:
            data = json.loads(archive.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as err:
        raise ConfigError(f"not an SB3 agent zip with a JSON 'data' file: {err}") from err
    return {k: v for k, v in data.items() if isinstance(v, dict) and SERIALIZED in v}


def _shape(name: str, item: dict) -> tuple[int, ...]:
    if "Box" not in str(item.get(":type:", "")):
        raise ConfigError(f"{name} is a {item.get(':type:')}, expected a gymnasium Box")
    try:
        shape = item["_shape"]
        return tuple(int(n) for n in (json.loads(shape) if isinstance(shape, str) else shape))
    except (KeyError, TypeError, ValueError) as err:
        raise ConfigError(f"{name} has no readable shape in its JSON ('_shape')") from err


def _policy_class(item: dict, algo_cls):
    """The class for a recorded `policy_class`: the algorithm's MlpPolicy for SB3's own module, the project's
    BoundedMeanPolicy for its module; ConfigError for any other."""
    from .bounded_policy import BoundedMeanPolicy

    sb3_policy = algo_cls.policy_aliases["MlpPolicy"]
    known = {sb3_policy.__module__: sb3_policy}
    if issubclass(BoundedMeanPolicy, sb3_policy):   # an actor-critic algorithm (PPO, A2C)
        # installed as ev_gym_agents; `python -m agents.train` from the repository root records agents.*
        known.update(dict.fromkeys((BoundedMeanPolicy.__module__, "agents.bounded_policy"), BoundedMeanPolicy))
    module = item.get("__module__")
    if module not in known:
        raise ConfigError(f"policy_class from module {module!r}; only SB3's own {sb3_policy.__module__} "
                          f"policies and {BoundedMeanPolicy.__module__}.BoundedMeanPolicy are loaded")
    return known[module]


def safe_custom_objects(zip_path: Path, algo_cls, observation_space, action_space) -> dict[str, Any]:
    """SB3 `custom_objects` replacing every pickled field of `zip_path` (see the module docstring); ConfigError
    if one cannot be replaced safely. `observation_space`/`action_space`: the task's env spaces."""
    from gymnasium import spaces

    custom: dict[str, Any] = {}
    for name, item in pickled_fields(zip_path).items():
        if name == "policy_class":
            custom[name] = _policy_class(item, algo_cls)
        elif name == "observation_space":
            shape = _shape(name, item)
            if len(shape) != 1 or shape[0] > observation_space.shape[0]:
                raise ConfigError(f"observation_space shape {shape} does not fit the task's "
                                  f"{observation_space.shape}")
            low, high = observation_space.low[:shape[0]], observation_space.high[:shape[0]]  # older agents: a prefix
            custom[name] = spaces.Box(low=low, high=high, dtype=np.float32)
        elif name == "action_space":
            if _shape(name, item) != action_space.shape:
                raise ConfigError(f"action_space shape {item.get('_shape')} is not the task's "
                                  f"{action_space.shape}")
            custom[name] = action_space
        elif name in SCHEDULE_FIELDS:
            custom[name] = _schedule(name, str(item.get("value_schedule", "")))
        elif name == "learning_rate" and item.get(":type:") == _LINEAR_TYPE:   # the raw "lin_<x>" of a config
            custom[name] = _linear(name, item.get("start"), item.get("end"), item.get("end_fraction"))
        elif name in RUNTIME_FIELDS:
            custom[name] = None
        else:
            raise ConfigError(f"field {name!r} is pickled ({item.get(':type:')}); agent files are "
                              "loaded without unpickling and ev_gym has no safe value for it")
    return custom


def _linear(name: str, start, end, end_fraction):
    """SB3's own LinearSchedule rebuilt from the numbers in the JSON text (ConfigError if they are not numbers)."""
    from stable_baselines3.common.utils import LinearSchedule

    try:
        return LinearSchedule(float(start), float(end), float(end_fraction))
    except (TypeError, ValueError):
        raise ConfigError(f"{name} is a pickled LinearSchedule whose numbers do not read "
                          f"({start!r}, {end!r}, {end_fraction!r}); refused") from None


def _schedule(name: str, text: str):
    """A schedule field from the text of its value: a constant (its float) or SB3's LinearSchedule (rebuilt);
    anything else is refused, since loading it would run its code."""
    if (match := _CONSTANT.match(text)) is not None:
        return float(match["val"])
    if (match := _LINEAR.match(text)) is not None:
        return _linear(name, match["start"], match["end"], match["frac"])
    raise ConfigError(f"{name} is a pickled schedule that is neither a constant nor SB3's LinearSchedule "
                      f"({text!r}); refused (loading it would run its code)")


def load_without_unpickling(zip_path: Path, algo_cls, observation_space, action_space):
    """The SB3 model of `zip_path` on CPU, loaded with `safe_custom_objects` (nothing unpickled)."""
    custom = safe_custom_objects(zip_path, algo_cls, observation_space, action_space)
    return algo_cls.load(zip_path, device="cpu", custom_objects=custom)
