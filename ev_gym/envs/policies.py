"""Baseline policies for EVColdCycle-v0 with the SB3 `predict` interface.

`StockPolicy`: the stock controls — all available regen (the kernel's rule-based regen and power
limiter do the rest) and no battery heating. `ThermostatPolicy`: stock regen plus a hysteresis
thermostat on the battery heater. Both read only the observation (battery temperature decoded with
`ev_gym.envs.env.decode_observation`) and work on a single observation (19,) or a batch (n, 19), so a
benchmark treats them like an SB3 model: `action, _ = policy.predict(obs, deterministic=True)`.
"""

from __future__ import annotations

import numpy as np

from ev_gym.envs.env import TASKS
from ev_gym.envs.observation import N_OBS, OBS_NAMES, OBS_OFFSET, OBS_SCALE
from ev_gym.errors import ConfigError

_I_TEMP = OBS_NAMES.index("battery_temp_c")
_I_PLUGGED = OBS_NAMES.index("plugged")


def _check_task(task: str) -> str:
    if task not in TASKS:
        raise ConfigError(f"task = {task!r}: allowed values {TASKS}")
    return task


def _batch(obs) -> tuple[np.ndarray, bool]:
    x = np.asarray(obs, dtype=np.float64)
    single = x.ndim == 1
    x = x.reshape(1, -1) if single else x
    if x.ndim != 2 or x.shape[1] != N_OBS:
        raise ValueError(f"observation must have shape ({N_OBS},) or (n, {N_OBS}), got {np.shape(obs)}")
    return x, single


def _assemble(task: str, regen_frac: np.ndarray, heater_frac: np.ndarray, single: bool) -> np.ndarray:
    """Actions in [-1, 1] from fractions in [0, 1] (inverse of the env's (x + 1) / 2 mapping)."""
    cols = {"regen_blend": [regen_frac], "preheat": [heater_frac], "both": [regen_frac, heater_frac]}[task]
    action = (2.0 * np.stack(cols, axis=1) - 1.0).astype(np.float32)
    return action[0] if single else action


class StockPolicy:
    """Stock BMW i3 behaviour: regen fraction 1 (the kernel's regen rule and limiter), heater off."""

    def __init__(self, task: str = "regen_blend"):
        self.task = _check_task(task)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        x, single = _batch(observation)
        n = x.shape[0]
        return _assemble(self.task, np.ones(n), np.zeros(n), single), None


class ThermostatPolicy:
    """Stock regen plus a battery-heater thermostat with hysteresis.

    The heater switches on (at `heater_frac` of its maximum) when the battery is below `on_below_c` and
    off above `off_above_c`; in between it keeps its last state per sub-env (reset at episode_start).
    `plugged_only=True` heats only in the plugged pre-conditioning window (grid energy, not battery).
    """

    def __init__(self, task: str = "preheat", *, on_below_c: float = 5.0, off_above_c: float = 10.0,
                 heater_frac: float = 1.0, plugged_only: bool = False):
        self.task = _check_task(task)
        if self.task == "regen_blend":
            raise ConfigError("ThermostatPolicy needs a heater action: task must be 'preheat' or 'both'")
        if not on_below_c <= off_above_c:
            raise ConfigError(f"on_below_c = {on_below_c!r} must be <= off_above_c = {off_above_c!r}")
        if not 0.0 <= heater_frac <= 1.0:
            raise ConfigError(f"heater_frac = {heater_frac!r}: must be within [0, 1]")
        self.on_below_c, self.off_above_c = float(on_below_c), float(off_above_c)
        self.heater_frac, self.plugged_only = float(heater_frac), bool(plugged_only)
        self._on: np.ndarray | None = None

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        x, single = _batch(observation)
        n = x.shape[0]
        temp_c = x[:, _I_TEMP] * OBS_SCALE[_I_TEMP] + OBS_OFFSET[_I_TEMP]
        if self._on is None or self._on.shape != (n,):
            self._on = np.zeros(n, dtype=bool)
        if episode_start is not None:
            self._on[np.asarray(episode_start, dtype=bool).reshape(n)] = False
        self._on = np.where(temp_c < self.on_below_c, True, np.where(temp_c > self.off_above_c, False, self._on))
        heat = self._on.copy()
        if self.plugged_only:
            heat &= x[:, _I_PLUGGED] > 0.5
        return _assemble(self.task, np.ones(n), np.where(heat, self.heater_frac, 0.0), single), None

    def reset(self) -> None:
        """Forget the hysteresis state (all heaters off)."""
        self._on = None
