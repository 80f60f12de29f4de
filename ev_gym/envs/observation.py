"""Observation encoding and the compiled env step shared by `EVColdCycleEnv` and the vector env.

Both envs call the functions here, and these call `ev_gym.model.kernel.step`: one copy of the physics, one
copy of the observation/reward code. Physics stays SI; normalisation happens only in `encode`
(``obs = clip((x - offset) / scale, low, high)``), and `decode_observation` inverts it.

Per-episode scalars live in a float64 vector indexed by `EP` and run-wide settings in one indexed by
`G`, so that a batch of sub-envs is a 2-D array (one row per sub-env).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from ev_gym.model.cabin import STOCK_CLIMATE_W
from ev_gym.model.jit import NO_ALLOC
from ev_gym.model.kernel import probe_charge_current_a, solve_step
from ev_gym.model.kernel import step as kernel_step
from ev_gym.model.layout import O, P, S, namespace
from ev_gym.model.plating import allowed_charge_current_a, excess_charge_current_a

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

# name, unit, value per step, weight field of RewardWeights (reward = sum of weight x term)
REWARD_TABLE: tuple[tuple[str, str, str, str], ...] = (
    ("battery_energy", "Wh", "-(OCV x current) x dt (positive while regen recovers)", "battery_per_wh"),
    ("grid_energy", "Wh", "-grid power x dt (plugged window)", "grid_per_wh"),
    ("plating", "A s", "-max(0, charge current - allowed(T_battery)) x dt", "plating_per_as"),
    ("trace_shortfall", "m", "-max(0, target - speed - tolerance) x dt (tolerance: driver params, 0.894 m/s)",
     "shortfall_per_m"),
    ("soc_floor", "-", "-1 on the step SOC falls below `soc_floor`", "soc_floor"),
    ("comfort", "K s", "-max(0, |cabin temperature - set-point| - comfort_band_k) x dt while driving, from "
     "comfort_grace_s after departure (end-of-step cabin temperature); 0 when the config has no cabin climate "
     "(`[cabin] enabled = false`, e.g. i3_stock)", "comfort_per_ks"),
)
REWARD_TERMS = tuple(row[0] for row in REWARD_TABLE)
N_TERMS = len(REWARD_TERMS)
RT = namespace("RT", REWARD_TERMS)

# Per-episode vector (one row per sub-env).
EP_NAMES = ("cycle_index", "offset", "n_drive", "n_pre", "k", "ambient_c", "initial_soc", "initial_battery_temp_c",
            "battery_j", "grid_j", "battery_heater_j", "regen_j", "plating_as", "missed", "shortfall_m", "comfort_ks",
            "cabin_heater_j")
E = namespace("E", EP_NAMES)
EP = dict(E._asdict())
N_EP = len(EP_NAMES)
# Run-wide settings vector; the reward weights are contiguous from w_battery_per_wh, in REWARD_TERMS order.
G_NAMES = ("dt_s", "soc_floor", "tolerance_mps", "capacity_ah", "comfort_on", "comfort_band_k", "comfort_grace_s",
           "w_battery_per_wh", "w_grid_per_wh", "w_plating_per_as", "w_shortfall_per_m", "w_soc_floor",
           "w_comfort_per_ks")
G = namespace("G", G_NAMES)
N_G = len(G_NAMES)
J_PER_WH = 3600.0


class RunArrays(NamedTuple):
    """Run-wide, read-only inputs of the compiled env step, built once by `env.Run` (the vector env passes
    the NamedTuple to numba as one argument)."""

    p: np.ndarray
    tab: np.ndarray
    g: np.ndarray                 # env_obs.G vector
    target_mps: np.ndarray        # all cycles' speed samples, concatenated
    grade_rad: np.ndarray         # per-step grade at the same indices (mean of adjacent samples, as simulate)
    offsets: np.ndarray           # int64, start of each cycle in target_mps
    n_drive: np.ndarray           # int64, steps of each cycle (samples - 1)
    plating_temp_c: np.ndarray
    plating_c_rate: np.ndarray
    preview_steps: np.ndarray     # int64
    regen_col: int
    battery_heater_col: int
    battery_heater_max_w: float
    cabin_col: int                # action column of the cabin heater (-1: the stock climate controller)
    cabin_heater_max_w: float     # the cabin PTC's rating (W)
    n_pre: int                    # plugged pre-conditioning steps (the low end when drawn per episode)
    n_pre_hi: int                 # high end of the plugged window (steps), drawn uniformly on reset
    ambient_lo_c: float           # reset draws: ambient and SOC ranges
    ambient_hi_c: float
    soc_lo: float
    soc_hi: float
    battery_temp_fixed_c: float   # NaN: soaked at ambient


@njit(cache=True)
def _put(obs, i: int, x: float) -> None:
    obs[i] = min(max((x - OBS_OFFSET[i]) / OBS_SCALE[i], OBS_LOW[i]), OBS_HIGH[i])


@njit(cache=True)
def full_regen_charge_current_a(p, tab, s, probe_o, ep, g, target, grade) -> float:
    """Charge current (A, >= 0) the next driving step would draw with regen share 1 and the heater off.

    `kernel.probe_charge_current_a` into the scratch record `probe_o` (the state does not advance): what the
    BMS/motor controller knows before braking. 0 in the plugged window and once the cycle is over.
    """
    k, n_pre, n_drive, off = int(ep[E.k]), int(ep[E.n_pre]), int(ep[E.n_drive]), int(ep[E.offset])
    if k < n_pre or k - n_pre >= n_drive:
        return 0.0
    j = off + k - n_pre
    return probe_charge_current_a(p, tab, s, probe_o, target[j], target[j + 1], grade[j], ep[E.ambient_c], 0.0, 0.0,
                                  1.0, 0.0, g[G.dt_s])


@njit(**NO_ALLOC)
def encode(p, tab, s, o, probe_o, ep, g, target, grade, plating_temp_c, plating_c_rate, preview_steps, obs) -> None:
    """Write the normalised observation of the current state into `obs` (float32, N_OBS); `probe_o` is scratch."""
    k, n_pre, n_drive, off = int(ep[E.k]), int(ep[E.n_pre]), int(ep[E.n_drive]), int(ep[E.offset])
    j = min(max(k - n_pre, 0), n_drive)  # current cycle sample
    v = s[S.speed_mps]
    _put(obs, OBS.speed_mps, v)
    _put(obs, OBS.requested_accel_mps2, (target[off + min(j + 1, n_drive)] - v) / g[G.dt_s])
    for i in range(preview_steps.size):
        _put(obs, OBS.target_speed_1s_mps + i, target[off + min(j + preview_steps[i], n_drive)])
    _put(obs, OBS.soc, s[S.soc])
    _put(obs, OBS.battery_temp_c, s[S.battery_temp_c])
    _put(obs, OBS.ambient_temp_c, ep[E.ambient_c])
    _put(obs, OBS.v_rc_v, s[S.v_rc_v])
    _put(obs, OBS.r_int_ohm, o[O.r_int_ohm])
    _put(obs, OBS.discharge_power_available_w, o[O.limit_discharge_w])
    _put(obs, OBS.charge_power_available_w, -o[O.limit_charge_w])
    _put(obs, OBS.progress_frac, k / (n_pre + n_drive))
    _put(obs, OBS.plugged, 1.0 if k < n_pre else 0.0)
    allowed_a = allowed_charge_current_a(plating_temp_c, plating_c_rate, s[S.battery_temp_c], g[G.capacity_ah])
    full_a = full_regen_charge_current_a(p, tab, s, probe_o, ep, g, target, grade)
    _put(obs, OBS.plating_free_charge_current_a, allowed_a)
    _put(obs, OBS.full_regen_charge_current_a, full_a)
    _put(obs, OBS.plating_free_regen_share, 1.0 if full_a <= allowed_a else allowed_a / full_a)
    _put(obs, OBS.cabin_temp_c, s[S.cabin_temp_c])
    _put(obs, OBS.cabin_setpoint_c, p[P.cabin.setpoint_c])
    _put(obs, OBS.time_to_departure_s, max(n_pre - k, 0) * g[G.dt_s])


@njit(cache=True)
def sample_episode(u0: float, u1: float, u2: float, n_cycles: int, amb_lo: float, amb_hi: float, soc_lo: float,
                   soc_hi: float):
    """(cycle index, ambient degC, initial SOC) from three uniform [0, 1) draws."""
    return (min(int(u0 * n_cycles), n_cycles - 1), amb_lo + u1 * (amb_hi - amb_lo), soc_lo + u2 * (soc_hi - soc_lo))


@njit(cache=True)
def sample_n_pre(u3: float, n_pre_lo: int, n_pre_hi: int) -> int:
    """Plugged-window steps drawn uniformly from {n_pre_lo, ..., n_pre_hi} with a uniform [0, 1) draw."""
    return min(n_pre_lo + int(u3 * (n_pre_hi - n_pre_lo + 1)), n_pre_hi)


@njit(**NO_ALLOC)
def reset_episode(p, tab, s, o, ep, g, target, cycle_index: int, offset: int, n_drive: int, n_pre: int,
                  ambient_c: float, initial_soc: float, battery_temp_c: float) -> None:
    """Start an episode: rest-equilibrium state (as pack.initial_state) and a kernel probe for `o`.

    The probe is one plugged, standing `kernel.solve_step` (the state does not advance): it fills the outputs
    the observation reads (resistance, power limits, evaluated at the initial state).
    """
    s[:] = 0.0
    s[S.speed_mps], s[S.soc], s[S.battery_temp_c] = target[offset], initial_soc, battery_temp_c
    s[S.cabin_temp_c] = ambient_c   # the cabin soaked at ambient
    ep[:] = 0.0
    ep[E.cycle_index], ep[E.offset], ep[E.n_drive], ep[E.n_pre] = cycle_index, offset, n_drive, n_pre
    ep[E.ambient_c], ep[E.initial_soc], ep[E.initial_battery_temp_c] = ambient_c, initial_soc, battery_temp_c
    solve_step(p, tab, s, o, 0.0, 0.0, 0.0, ambient_c, 0.0, 0.0, 1.0, 1.0, g[G.dt_s])


@njit(**NO_ALLOC)
def advance(p, tab, s, o, ep, g, target, grade, plating_temp_c, plating_c_rate, regen_frac: float,
            heater_w: float, terms, cabin_heater_w: float = STOCK_CLIMATE_W):
    """One env step through `kernel.step`; accumulates episode totals, writes the unweighted reward
    terms into `terms` and returns (reward, terminated, truncated). `cabin_heater_w` < 0: the stock climate
    controller sets the cabin heater; >= 0 replaces its heater command (W)."""
    k, n_pre, n_drive, off = int(ep[E.k]), int(ep[E.n_pre]), int(ep[E.n_drive]), int(ep[E.offset])
    dt, amb, tb_start = g[G.dt_s], ep[E.ambient_c], s[S.battery_temp_c]
    plugged = k < n_pre
    if plugged:  # standing, heater and aux from the grid
        kernel_step(p, tab, s, o, 0.0, 0.0, 0.0, amb, 0.0, heater_w, regen_frac, 1.0, dt, cabin_heater_w)
    else:
        j = off + k - n_pre
        kernel_step(p, tab, s, o, target[j], target[j + 1], grade[j], amb, 0.0, heater_w, regen_frac, 0.0, dt,
                    cabin_heater_w)
    allowed_a = allowed_charge_current_a(plating_temp_c, plating_c_rate, tb_start, g[G.capacity_ah])
    excess_a = excess_charge_current_a(o[O.battery_current_a], allowed_a)
    err, tol = o[O.speed_error_mps], g[G.tolerance_mps]
    lag_mps = 0.0 if plugged else max(0.0, err - tol)
    ep[E.battery_j] += o[O.battery_chem_power_w] * dt
    ep[E.grid_j] += o[O.power_grid_w] * dt
    ep[E.battery_heater_j] += o[O.battery_heater_power_w] * dt
    ep[E.regen_j] += max(0.0, -o[O.power_motor_elec_w]) * dt
    ep[E.plating_as] += excess_a * dt
    ep[E.shortfall_m] += lag_mps * dt
    if (not plugged) and abs(err) > tol:
        ep[E.missed] += 1.0
    discomfort_k = 0.0
    if (not plugged) and g[G.comfort_on] > 0.5 and (k + 1 - n_pre) * dt > g[G.comfort_grace_s]:
        discomfort_k = max(0.0, abs(o[O.cabin_temp_c] - p[P.cabin.setpoint_c]) - g[G.comfort_band_k])
    ep[E.comfort_ks] += discomfort_k * dt
    ep[E.cabin_heater_j] += o[O.cabin_heater_power_w] * dt
    ep[E.k] = k + 1
    terminated = s[S.soc] < g[G.soc_floor]
    truncated = (not terminated) and k + 1 >= n_pre + n_drive
    terms[RT.battery_energy] = -o[O.battery_chem_power_w] * dt / J_PER_WH
    terms[RT.grid_energy] = -o[O.power_grid_w] * dt / J_PER_WH
    terms[RT.plating] = -excess_a * dt
    terms[RT.trace_shortfall] = -lag_mps * dt
    terms[RT.soc_floor] = -1.0 if terminated else 0.0
    terms[RT.comfort] = -discomfort_k * dt
    reward = 0.0
    for i in range(N_TERMS):
        reward += g[G.w_battery_per_wh + i] * terms[i]
    return reward, terminated, truncated


@njit(cache=True)
def _share(x: float) -> float:
    """An action component in [-1, 1] (clipped) -> a share in [0, 1]: (x + 1) / 2."""
    return 0.5 * (min(max(x, -1.0), 1.0) + 1.0)


@njit(cache=True)
def action_to_controls(action, regen_col: int, battery_heater_col: int, battery_heater_max_w: float,
                       cabin_col: int = -1, cabin_max_w: float = 0.0):
    """(regen_frac, heater_w, cabin_heater_w) from an action in [-1, 1] (clipped): x -> (x + 1) / 2 of the range.

    A task without a regen action uses regen 1 (stock); without a heater action, heater 0; without a cabin
    action, `STOCK_CLIMATE_W` (the stock climate controller sets the cabin heater).
    """
    regen, heater, cabin = 1.0, 0.0, STOCK_CLIMATE_W
    if regen_col >= 0:
        regen = _share(float(action[regen_col]))
    if battery_heater_col >= 0:
        heater = _share(float(action[battery_heater_col])) * battery_heater_max_w
    if cabin_col >= 0:
        cabin = _share(float(action[cabin_col])) * cabin_max_w
    return regen, heater, cabin


@njit(**NO_ALLOC)
def env_step(p, tab, s, o, probe_o, ep, g, target, grade, plating_temp_c, plating_c_rate, preview_steps, action,
             regen_col: int, battery_heater_col: int, battery_heater_max_w: float, obs, terms, cabin_col: int,
             cabin_max_w: float):
    """Single-env step in one compiled call. Returns (ok, reward, terminated, truncated, regen, heater, cabin);
    ok is False (and nothing advanced) when the action holds NaN or inf.

    Arrays are passed flat, not as a NamedTuple: unboxing a NamedTuple of arrays costs ~1.4 us more per call
    (measured), which a single env pays every step (the vector env pays it once per batch)."""
    for i in range(action.size):
        if not np.isfinite(action[i]):
            return False, 0.0, False, False, 0.0, 0.0, 0.0
    regen, heater, cabin = action_to_controls(action, regen_col, battery_heater_col, battery_heater_max_w, cabin_col,
                                              cabin_max_w)
    reward, terminated, truncated = advance(p, tab, s, o, ep, g, target, grade, plating_temp_c, plating_c_rate,
                                            regen, heater, terms, cabin)
    encode(p, tab, s, o, probe_o, ep, g, target, grade, plating_temp_c, plating_c_rate, preview_steps, obs)
    return True, reward, terminated, truncated, regen, heater, cabin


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
    """The reward table (markdown) from REWARD_TABLE and the default weights (RewardWeights field -> value)."""
    rows = ["| term | unit | value per step | weight (default) |", "|---|---|---|---|"]
    for name, unit, text, weight in REWARD_TABLE:
        rows.append(f"| {name} | {unit} | {text} | {weight} = {_num(default_weights[weight])} |")
    return "\n".join(rows)
