"""Compiled entry points of the single env: reset and step in one call each.

They take the fields of `core.RunArrays` and the sub-env buffer `w` flat and bundle them inside numba: unboxing a
NamedTuple of arrays at the Python boundary costs ~1.4 us per call (measured), which a single env would pay every
step (the vector env passes its bundles once per batch, see vector_env.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ev_gym.envs.core import RunArrays, advance, buffers, reset_episode
from ev_gym.envs.observation import encode
from ev_gym.model.jit import NO_ALLOC


@njit(**NO_ALLOC)
def env_reset(p, tab, g, target_mps, grade_rad, offsets, n_drive, plating_temp_c, plating_c_rate, preview_steps, w,
              cycle_index: int, n_pre: int, ambient_c: float, initial_soc: float, battery_temp_c: float, obs) -> None:
    """`core.reset_episode`, then the first observation into `obs`."""
    r = RunArrays(p, tab, g, target_mps, grade_rad, offsets, n_drive, plating_temp_c, plating_c_rate, preview_steps)
    e = buffers(w)
    reset_episode(r, e, cycle_index, n_pre, ambient_c, initial_soc, battery_temp_c)
    encode(r, e, obs)


@njit(**NO_ALLOC)
def env_step(p, tab, g, target_mps, grade_rad, offsets, n_drive, plating_temp_c, plating_c_rate, preview_steps, w,
             action, obs):
    """`core.advance`, then the observation into `obs`. Returns (ok, reward, terminated, truncated); ok is False
    (and nothing advanced) when the action holds NaN or inf."""
    for i in range(action.size):
        if not np.isfinite(action[i]):
            return False, 0.0, False, False
    r = RunArrays(p, tab, g, target_mps, grade_rad, offsets, n_drive, plating_temp_c, plating_c_rate, preview_steps)
    e = buffers(w)
    reward, terminated, truncated = advance(r, e, action)
    encode(r, e, obs)
    return True, reward, terminated, truncated
