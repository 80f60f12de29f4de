"""Observation encoding and the compiled env step shared by `EVColdCycleEnv` and the vector env.

Both envs call the functions here, and these call `ev_gym.model.kernel.step`: one copy of the physics, one
copy of the observation/reward code. Physics stays SI; normalisation happens only in `encode`
(``obs = clip((x - offset) / scale, low, high)``), and `decode_observation` inverts it.

Per-episode scalars live in a float64 vector indexed by `EP` and run-wide settings in one indexed by
`G`, so that a batch of sub-envs is a 2-D array (one row per sub-env).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ev_gym.model.kernel import step as kernel_step
from ev_gym.model.layout import N_OUT, OUT, STATE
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
     "(kernel probe on a copy of the state); 0 while plugged and at the episode end"),
    ("plating_free_regen_share", "-", 0.0, 1.0, 0.0, 1.0,
     "min(1, plating_free_charge_current_a / full_regen_charge_current_a); 1 when no charge current"),
)
OBS_NAMES = tuple(row[0] for row in OBS_TABLE)
N_OBS = len(OBS_TABLE)
OBS_OFFSET = np.array([row[2] for row in OBS_TABLE])
OBS_SCALE = np.array([row[3] for row in OBS_TABLE])
OBS_LOW = np.array([row[4] for row in OBS_TABLE], dtype=np.float32)
OBS_HIGH = np.array([row[5] for row in OBS_TABLE], dtype=np.float32)
_I_SOC = OBS_NAMES.index("soc")

REWARD_TERMS = ("battery_energy", "grid_energy", "plating", "trace_shortfall", "soc_floor")

# Per-episode vector.
EP = {name: i for i, name in enumerate(
    "cycle_index offset n_drive n_pre k ambient_c initial_soc initial_battery_temp_c battery_j grid_j "
    "heater_j regen_j plating_as missed shortfall_m".split())}
N_EP = len(EP)
# Run-wide settings vector; the five reward weights are contiguous from w_battery_per_wh.
G = {name: i for i, name in enumerate(
    "dt_s soc_floor tolerance_mps capacity_ah w_battery_per_wh w_grid_per_wh w_plating_per_as "
    "w_shortfall_per_m w_soc_floor".split())}
N_G = len(G)

E_CYC, E_OFF, E_NDR, E_NPRE, E_K, E_AMB = EP["cycle_index"], EP["offset"], EP["n_drive"], EP["n_pre"], EP["k"], \
    EP["ambient_c"]
E_SOC0, E_TB0, E_BATT, E_GRID, E_HEAT, E_REGEN = EP["initial_soc"], EP["initial_battery_temp_c"], \
    EP["battery_j"], EP["grid_j"], EP["heater_j"], EP["regen_j"]
E_PLAT, E_MISS, E_SHORT = EP["plating_as"], EP["missed"], EP["shortfall_m"]
G_DT, G_FLOOR, G_TOL, G_CAP, G_W0 = G["dt_s"], G["soc_floor"], G["tolerance_mps"], G["capacity_ah"], \
    G["w_battery_per_wh"]
S_V, S_SOC, S_VRC, S_TB = STATE["speed_mps"], STATE["soc"], STATE["v_rc_v"], STATE["battery_temp_c"]
O_CHEM, O_GRID, O_I, O_ERR = OUT["battery_chem_power_w"], OUT["power_grid_w"], OUT["battery_current_a"], \
    OUT["speed_error_mps"]
O_HEAT, O_ELEC, O_RINT = OUT["power_heater_w"], OUT["power_motor_elec_w"], OUT["r_int_ohm"]
O_LDIS, O_LCHG = OUT["limit_discharge_w"], OUT["limit_charge_w"]
J_PER_WH = 3600.0


@njit(cache=True)
def _put(obs, i: int, x: float) -> None:
    obs[i] = min(max((x - OBS_OFFSET[i]) / OBS_SCALE[i], OBS_LOW[i]), OBS_HIGH[i])


@njit(cache=True)
def full_regen_charge_current_a(p, tab, s, ep, g, target, grade) -> float:
    """Charge current (A, >= 0) the next driving step would draw with regen share 1 and the heater off.

    A `kernel.step` on copies of the state and outputs (nothing advances): what the BMS/motor controller
    knows before braking. 0 in the plugged window and once the cycle is over.
    """
    k, n_pre, n_drive, off = int(ep[E_K]), int(ep[E_NPRE]), int(ep[E_NDR]), int(ep[E_OFF])
    if k < n_pre or k - n_pre >= n_drive:
        return 0.0
    j = off + k - n_pre
    probe_s = s.copy()
    probe_o = np.zeros(N_OUT)
    kernel_step(p, tab, probe_s, probe_o, target[j], target[j + 1], grade[j], ep[E_AMB], 0.0, 0.0, 1.0, 0.0, g[G_DT])
    return max(0.0, -probe_o[O_I])


@njit(cache=True)
def encode(p, tab, s, o, ep, g, target, grade, plating_temp_c, plating_c_rate, preview_steps, obs) -> None:
    """Write the normalised observation of the current state into `obs` (float32, N_OBS)."""
    k, n_pre, n_drive, off = int(ep[E_K]), int(ep[E_NPRE]), int(ep[E_NDR]), int(ep[E_OFF])
    j = min(max(k - n_pre, 0), n_drive)  # current cycle sample
    v = s[S_V]
    _put(obs, 0, v)
    _put(obs, 1, (target[off + min(j + 1, n_drive)] - v) / g[G_DT])
    for i in range(preview_steps.size):
        _put(obs, 2 + i, target[off + min(j + preview_steps[i], n_drive)])
    b = 2 + preview_steps.size
    _put(obs, b, s[S_SOC])
    _put(obs, b + 1, s[S_TB])
    _put(obs, b + 2, ep[E_AMB])
    _put(obs, b + 3, s[S_VRC])
    _put(obs, b + 4, o[O_RINT])
    _put(obs, b + 5, o[O_LDIS])
    _put(obs, b + 6, -o[O_LCHG])
    _put(obs, b + 7, k / (n_pre + n_drive))
    _put(obs, b + 8, 1.0 if k < n_pre else 0.0)
    allowed_a = allowed_charge_current_a(plating_temp_c, plating_c_rate, s[S_TB], g[G_CAP])
    full_a = full_regen_charge_current_a(p, tab, s, ep, g, target, grade)
    _put(obs, b + 9, allowed_a)
    _put(obs, b + 10, full_a)
    _put(obs, b + 11, 1.0 if full_a <= allowed_a else allowed_a / full_a)


@njit(cache=True)
def sample_episode(u0: float, u1: float, u2: float, n_cycles: int, amb_lo: float, amb_hi: float, soc_lo: float,
                   soc_hi: float):
    """(cycle index, ambient degC, initial SOC) from three uniform [0, 1) draws."""
    return (min(int(u0 * n_cycles), n_cycles - 1), amb_lo + u1 * (amb_hi - amb_lo), soc_lo + u2 * (soc_hi - soc_lo))


@njit(cache=True)
def reset_episode(p, tab, s, o, ep, g, target, cycle_index: int, offset: int, n_drive: int, n_pre: int,
                  ambient_c: float, initial_soc: float, battery_temp_c: float) -> None:
    """Start an episode: rest-equilibrium state (as layout.initial_state) and a kernel probe for `o`.

    The probe is one plugged, standing `kernel.step` on a copy of the state: it fills the outputs the
    observation reads (resistance, power limits, evaluated at the initial state) without advancing it.
    """
    s[:] = 0.0
    s[S_V], s[S_SOC], s[S_TB] = target[offset], initial_soc, battery_temp_c
    ep[:] = 0.0
    ep[E_CYC], ep[E_OFF], ep[E_NDR], ep[E_NPRE] = cycle_index, offset, n_drive, n_pre
    ep[E_AMB], ep[E_SOC0], ep[E_TB0] = ambient_c, initial_soc, battery_temp_c
    probe = s.copy()
    kernel_step(p, tab, probe, o, 0.0, 0.0, 0.0, ambient_c, 0.0, 0.0, 1.0, 1.0, g[G_DT])


@njit(cache=True)
def advance(p, tab, s, o, ep, g, target, grade, plating_temp_c, plating_c_rate, regen_frac: float,
            heater_w: float, terms):
    """One env step through `kernel.step`; accumulates episode totals, writes the unweighted reward
    terms into `terms` and returns (reward, terminated, truncated)."""
    k, n_pre, n_drive, off = int(ep[E_K]), int(ep[E_NPRE]), int(ep[E_NDR]), int(ep[E_OFF])
    dt, amb, tb_start = g[G_DT], ep[E_AMB], s[S_TB]
    plugged = k < n_pre
    if plugged:  # standing, heater and aux from the grid
        kernel_step(p, tab, s, o, 0.0, 0.0, 0.0, amb, 0.0, heater_w, regen_frac, 1.0, dt)
    else:
        j = off + k - n_pre
        kernel_step(p, tab, s, o, target[j], target[j + 1], grade[j], amb, 0.0, heater_w, regen_frac, 0.0, dt)
    allowed_a = allowed_charge_current_a(plating_temp_c, plating_c_rate, tb_start, g[G_CAP])
    excess_a = excess_charge_current_a(o[O_I], allowed_a)
    err, tol = o[O_ERR], g[G_TOL]
    lag_mps = 0.0 if plugged else max(0.0, err - tol)
    ep[E_BATT] += o[O_CHEM] * dt
    ep[E_GRID] += o[O_GRID] * dt
    ep[E_HEAT] += o[O_HEAT] * dt
    ep[E_REGEN] += max(0.0, -o[O_ELEC]) * dt
    ep[E_PLAT] += excess_a * dt
    ep[E_SHORT] += lag_mps * dt
    if (not plugged) and abs(err) > tol:
        ep[E_MISS] += 1.0
    ep[E_K] = k + 1
    terminated = s[S_SOC] < g[G_FLOOR]
    truncated = (not terminated) and k + 1 >= n_pre + n_drive
    terms[0] = -o[O_CHEM] * dt / J_PER_WH
    terms[1] = -o[O_GRID] * dt / J_PER_WH
    terms[2] = -excess_a * dt
    terms[3] = -lag_mps * dt
    terms[4] = -1.0 if terminated else 0.0
    reward = 0.0
    for i in range(5):
        reward += g[G_W0 + i] * terms[i]
    return reward, terminated, truncated


@njit(cache=True)
def action_to_controls(action, regen_col: int, heater_col: int, heater_max_w: float):
    """(regen_frac, heater_w) from an action in [-1, 1] (clipped): x -> (x + 1) / 2 of the range.

    A task without a regen action uses regen 1 (stock); without a heater action, heater 0.
    """
    regen, heater = 1.0, 0.0
    if regen_col >= 0:
        regen = 0.5 * (min(max(float(action[regen_col]), -1.0), 1.0) + 1.0)
    if heater_col >= 0:
        heater = 0.5 * (min(max(float(action[heater_col]), -1.0), 1.0) + 1.0) * heater_max_w
    return regen, heater


@njit(cache=True)
def env_step(p, tab, s, o, ep, g, target, grade, plating_temp_c, plating_c_rate, preview_steps, action,
             regen_col: int, heater_col: int, heater_max_w: float, obs, terms):
    """Single-env step in one compiled call. Returns (ok, reward, terminated, truncated, regen, heater);
    ok is False (and nothing advanced) when the action holds NaN or inf."""
    for i in range(action.size):
        if not np.isfinite(action[i]):
            return False, 0.0, False, False, 0.0, 0.0
    regen, heater = action_to_controls(action, regen_col, heater_col, heater_max_w)
    reward, terminated, truncated = advance(p, tab, s, o, ep, g, target, grade, plating_temp_c, plating_c_rate,
                                            regen, heater, terms)
    encode(p, tab, s, o, ep, g, target, grade, plating_temp_c, plating_c_rate, preview_steps, obs)
    return True, reward, terminated, truncated, regen, heater


def decode_observation(obs) -> dict[str, float]:
    """Physical values (units as in the names) of a normalised observation (clipped values stay clipped)."""
    x = np.asarray(obs, dtype=np.float64)
    if x.shape != (N_OBS,):
        raise ValueError(f"decode_observation: expected shape ({N_OBS},), got {x.shape}")
    values = x * OBS_SCALE + OBS_OFFSET
    return dict(zip(OBS_NAMES, values.tolist(), strict=True))
