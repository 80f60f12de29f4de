"""The observation of EVColdCycle-v0: its declared table, the compiled encoder and the decoder.

Physics stays SI; normalisation happens only in `encode` (``obs = clip((x - offset) / scale, low, high)``), and
`decode_observation` inverts it. The env's step, reset and reward are in `ev_gym.envs.core`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ev_gym.envs.core import REWARD_TABLE, E, G
from ev_gym.model.jit import NO_ALLOC
from ev_gym.model.kernel import probe_charge_current_a
from ev_gym.model.layout import O, P, S, U, namespace
from ev_gym.model.plating import allowed_charge_current_a

PREVIEW_S = (1.0, 2.0, 3.0, 5.0, 10.0)  # target-speed preview horizons (s ahead of the current sample)

# name, physical unit, offset, scale, normalised low, normalised high, description
OBS_TABLE: tuple[tuple[str, str, float, float, float, float, str], ...] = (
    ("speed_mps", "m/s", 0.0, 40.0, 0.0, 1.0, "vehicle speed"),
    ("requested_accel_mps2", "m/s^2", 0.0, 5.0, -1.0, 1.0, "(next target speed - speed) / dt_s"),
    *((f"target_speed_{int(t)}s_mps", "m/s", 0.0, 40.0, 0.0, 1.0, f"target speed {t:g} s ahead")
      for t in PREVIEW_S),
    ("soc", "-", 0.0, 1.0, 0.0, 1.0, "state of charge"),
    ("battery_temp_c", "degC", 10.0, 35.0, -1.0, 1.0, "battery temperature"),
    ("ambient_temp_c", "degC", 10.0, 35.0, -1.0, 1.0, "ambient temperature"),
    ("v_rc_v", "V", 0.0, 50.0, -1.0, 1.0, "RC-branch voltage (pack)"),
    ("r_int_ohm", "Ohm", 0.0, 2.0, 0.0, 1.0, "R0 + R1 (pack) at the last step's state"),
    ("discharge_power_available_w", "W", 0.0, 200e3, 0.0, 1.0, "limiter's discharge power limit"),
    ("charge_power_available_w", "W", 0.0, 200e3, 0.0, 1.0, "limiter's charge power limit (magnitude)"),
    ("progress_frac", "-", 0.0, 1.0, 0.0, 1.0, "steps done / episode steps (incl. plugged window)"),
    ("plugged", "-", 0.0, 1.0, 0.0, 1.0, "1 in the plugged pre-conditioning window, 0 driving"),
    ("plating_free_charge_current_a", "A", 0.0, 100.0, 0.0, 1.0,
     "allowed (plating-free) charge current at the battery temperature: derating table x capacity"),
    ("full_regen_charge_current_a", "A", 0.0, 200.0, 0.0, 1.0,
     "battery charge current (magnitude, 0 if discharging) of the next step with full regen, heater off "
     "(kernel probe, the state not advanced); 0 while plugged and at the episode end"),
    ("plating_free_regen_share", "-", 0.0, 1.0, 0.0, 1.0,
     "min(1, plating_free_charge_current_a / full_regen_charge_current_a); 1 when no charge current"),
    ("cabin_temp_c", "degC", 10.0, 35.0, -1.0, 1.0, "cabin temperature"),
    ("cabin_setpoint_c", "degC", 10.0, 35.0, -1.0, 1.0, "climate set-point (config [cabin] setpoint_c)"),
    ("time_to_departure_s", "s", 0.0, 3600.0, 0.0, 24.0, "time left in the plugged window (0 while driving)"),
)
OBS_NAMES = tuple(row[0] for row in OBS_TABLE)
OBS = namespace("OBS", OBS_NAMES)
N_OBS = len(OBS_TABLE)
OBS_OFFSET = np.array([row[2] for row in OBS_TABLE])
OBS_SCALE = np.array([row[3] for row in OBS_TABLE])
OBS_LOW = np.array([row[4] for row in OBS_TABLE], dtype=np.float32)
OBS_HIGH = np.array([row[5] for row in OBS_TABLE], dtype=np.float32)



@njit(cache=True)
def _put(obs, i: int, x: float) -> None:
    obs[i] = min(max((x - OBS_OFFSET[i]) / OBS_SCALE[i], OBS_LOW[i]), OBS_HIGH[i])


@njit(cache=True)
def full_regen_charge_current_a(r, e) -> float:
    """Charge current (A, >= 0) the next driving step would draw with regen share 1 and the heaters off.

    `kernel.probe_charge_current_a` with the probe inputs `e.probe_u` into the scratch record `e.probe_o` (the
    state does not advance): what the BMS/motor controller knows before braking. 0 in the plugged window and
    once the cycle is over.
    """
    ep = e.ep
    k, n_pre, n_drive, off = int(ep[E.k]), int(ep[E.n_pre]), int(ep[E.n_drive]), int(ep[E.offset])
    if k < n_pre or k - n_pre >= n_drive:
        return 0.0
    j = off + k - n_pre
    pu = e.probe_u
    pu[U.target_now_mps], pu[U.target_next_mps], pu[U.grade_rad] = r.target_mps[j], r.target_mps[j + 1], \
        r.grade_rad[j]
    return probe_charge_current_a(r.p, r.tab, e.s, pu, e.probe_o)


@njit(**NO_ALLOC)
def encode(r, e, obs) -> None:
    """Write the normalised observation of the current state into `obs` (float32, N_OBS)."""
    s, o, ep, g, target = e.s, e.o, e.ep, r.g, r.target_mps
    k, n_pre, n_drive, off = int(ep[E.k]), int(ep[E.n_pre]), int(ep[E.n_drive]), int(ep[E.offset])
    j = min(max(k - n_pre, 0), n_drive)  # current cycle sample
    v = s[S.speed_mps]
    _put(obs, OBS.speed_mps, v)
    _put(obs, OBS.requested_accel_mps2, (target[off + min(j + 1, n_drive)] - v) / g[G.dt_s])
    for i in range(r.preview_steps.size):
        _put(obs, OBS.target_speed_1s_mps + i, target[off + min(j + r.preview_steps[i], n_drive)])
    _put(obs, OBS.soc, s[S.soc])
    _put(obs, OBS.battery_temp_c, s[S.battery_temp_c])
    _put(obs, OBS.ambient_temp_c, ep[E.ambient_temp_c])
    _put(obs, OBS.v_rc_v, s[S.v_rc_v])
    _put(obs, OBS.r_int_ohm, o[O.r_int_ohm])
    _put(obs, OBS.discharge_power_available_w, o[O.limit_discharge_w])
    _put(obs, OBS.charge_power_available_w, -o[O.limit_charge_w])
    _put(obs, OBS.progress_frac, k / (n_pre + n_drive))
    _put(obs, OBS.plugged, 1.0 if k < n_pre else 0.0)
    allowed_a = allowed_charge_current_a(r.plating_temp_c, r.plating_c_rate, s[S.battery_temp_c], g[G.capacity_ah])
    full_a = full_regen_charge_current_a(r, e)
    _put(obs, OBS.plating_free_charge_current_a, allowed_a)
    _put(obs, OBS.full_regen_charge_current_a, full_a)
    _put(obs, OBS.plating_free_regen_share, 1.0 if full_a <= allowed_a else allowed_a / full_a)
    _put(obs, OBS.cabin_temp_c, s[S.cabin_temp_c])
    _put(obs, OBS.cabin_setpoint_c, r.p[P.cabin.setpoint_c])
    _put(obs, OBS.time_to_departure_s, max(n_pre - k, 0) * g[G.dt_s])


def decode_observation(obs) -> dict[str, float]:
    """Physical values (units as in the names) of a normalised observation (clipped values stay clipped)."""
    x = np.asarray(obs, dtype=np.float64)
    if x.shape != (N_OBS,):
        raise ValueError(f"decode_observation: expected shape ({N_OBS},), got {x.shape}")
    values = x * OBS_SCALE + OBS_OFFSET
    return dict(zip(OBS_NAMES, values.tolist(), strict=True))


def _num(x: float) -> str:
    return f"{x:g}"


def observation_table_md() -> str:
    """The observation table (markdown) from OBS_TABLE: the one source of the docstring and docs tables."""
    rows = ["| idx | name | unit | offset | scale | low | high | meaning |", "|---|---|---|---|---|---|---|---|"]
    for i, (name, unit, offset, scale, low, high, text) in enumerate(OBS_TABLE):
        rows.append(f"| {i} | {name} | {unit} | {_num(offset)} | {_num(scale)} | {_num(low)} | {_num(high)} | {text} |")
    return "\n".join(rows)


def reward_table_md(default_weights: dict[str, float]) -> str:
    """The reward table (markdown) from core.REWARD_TABLE and the default weights (RewardWeights field -> value)."""
    rows = ["| term | unit | value per step | weight (default) |", "|---|---|---|---|"]
    for name, unit, text, weight in REWARD_TABLE:
        rows.append(f"| {name} | {unit} | {text} | {weight} = {_num(default_weights[weight])} |")
    return "\n".join(rows)
