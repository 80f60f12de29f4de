"""Compiled stage runs for the hindsight optimum and the MPC: the env's own step (`observation.advance`, which
calls `ev_gym.model.kernel.step`) over a stage, with the per-step regen oracle inside. No physics here.

A *stage* is `n_steps` env steps with the battery-heater and cabin-heater action columns held. The regen
column (when the task has one) is chosen at every driving step by `oracle_step`: the candidate with the best
immediate reward among `levels` (env actions, descending) and the two "kink" shares at which the charge current
equals the plating-free current (found with the kernel's probe). Where full regen stays below the plating-free
current, full regen (+1) is the exact argmax (more regen only recovers more energy; no plating term), so the
candidates are only tried on the plating-risk steps (tests/test_optimum.py checks the shortcut against trying
every level at every step).

Actions are float32 env actions in [-1, 1]: the oracle evaluates them through `action_to_controls` exactly as
`env.step` does, so a replay of the recorded actions through the env reproduces the stage rewards bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ev_gym.envs.observation import E, G, action_to_controls, advance
from ev_gym.model.kernel import probe_charge_current_a
from ev_gym.model.layout import S
from ev_gym.model.plating import allowed_charge_current_a


@njit(cache=True)
def _copy(dst, src) -> None:
    for i in range(src.size):
        dst[i] = src[i]


@njit(cache=True)
def _advance_action(r, s, o, ep, terms, action):
    regen, heater, cabin = action_to_controls(action, r.regen_col, r.heater_col, r.heater_max_w, r.cabin_col,
                                              r.cabin_heater_max_w)
    return advance(r.p, r.tab, s, o, ep, r.g, r.target_mps, r.grade_rad, r.plating_temp_c, r.plating_c_rate,
                   regen, heater, terms, cabin)


@njit(cache=True)
def _charge_current_a(r, s, probe_o, ep, action) -> float:
    """Charge current (A, >= 0) of the next driving step with `action` (kernel probe, `s` untouched)."""
    regen, heater, cabin = action_to_controls(action, r.regen_col, r.heater_col, r.heater_max_w, r.cabin_col,
                                              r.cabin_heater_max_w)
    j = int(ep[E.offset] + ep[E.k] - ep[E.n_pre])
    return probe_charge_current_a(r.p, r.tab, s, probe_o, r.target_mps[j], r.target_mps[j + 1], r.grade_rad[j],
                                  ep[E.ambient_c], 0.0, heater, regen, 0.0, r.g[G.dt_s], cabin)


@njit(cache=True)
def _kink_action(r, s, probe_o, ep, action, full_a: float, allowed_a: float) -> tuple:
    """Two env actions near the regen share at which the charge current equals `allowed_a`: the linear guess
    allowed / full and one secant correction through the probe."""
    col = r.regen_col
    share1 = allowed_a / full_a
    action[col] = np.float32(2.0 * share1 - 1.0)
    i1 = _charge_current_a(r, s, probe_o, ep, action)
    share2 = share1 * allowed_a / i1 if i1 > 0.0 else share1
    share2 = min(max(share2, 0.0), 1.0)
    return np.float32(2.0 * share1 - 1.0), np.float32(2.0 * share2 - 1.0)


@njit(cache=True)
def oracle_step(r, s, o, probe_o, ep, terms, action, levels, brute: bool, sc_s, sc_o, sc_ep):
    """One env step; with a regen column, `action[regen_col]` is set to the oracle's choice first.

    `brute`: try every candidate at every driving step (no shortcut; for the test). `sc_*`: scratch rows.
    Returns (reward, terminated, truncated)."""
    col = r.regen_col
    if col >= 0:
        action[col] = np.float32(1.0)
        if ep[E.k] >= ep[E.n_pre]:
            full_a = _charge_current_a(r, s, probe_o, ep, action)
            allowed_a = allowed_charge_current_a(r.plating_temp_c, r.plating_c_rate, s[S.battery_temp_c],
                                                 r.g[G.capacity_ah])
            if brute or full_a > allowed_a:
                k1, k2 = _kink_action(r, s, probe_o, ep, action, full_a, allowed_a) if full_a > 0.0 else (np.float32(1.0), np.float32(1.0))
                _copy(sc_s, s)
                _copy(sc_o, o)
                _copy(sc_ep, ep)
                best_a, best_r = np.float32(1.0), -np.inf
                for i in range(levels.size + 2):
                    a = levels[i] if i < levels.size else (k1 if i == levels.size else k2)
                    action[col] = a
                    rew, _, _ = _advance_action(r, s, o, ep, terms, action)
                    _copy(s, sc_s)
                    _copy(o, sc_o)
                    _copy(ep, sc_ep)
                    if rew > best_r + 1e-12:
                        best_a, best_r = a, rew
                action[col] = best_a
    return _advance_action(r, s, o, ep, terms, action)


@njit(cache=True)
def run_stage(r, s, o, probe_o, ep, terms, action, n_steps: int, levels, brute: bool, log, log_at: int):
    """`n_steps` oracle steps with the held columns of `action`. `log` (steps x actions, float32; size 0: none)
    receives each step's action from row `log_at`. Returns (stage reward, episode over)."""
    sc_s, sc_o, sc_ep = np.empty_like(s), np.empty_like(o), np.empty_like(ep)
    total = 0.0
    for i in range(n_steps):
        rew, te, tr = oracle_step(r, s, o, probe_o, ep, terms, action, levels, brute, sc_s, sc_o, sc_ep)
        total += rew
        if log.shape[0] > 0:
            for j in range(action.size):
                log[log_at + i, j] = action[j]
        if te or tr:
            return total, True
    return total, False


@njit(cache=True)
def interp2(v, gb, gc, xb: float, xc: float) -> float:
    """Bilinear interpolation of v[len(gb), len(gc)] at (xb, xc); edge values held outside the grid (a grid
    of one point is a constant)."""
    ib, fb = _locate(gb, xb)
    ic, fc = _locate(gc, xc)
    ib1, ic1 = min(ib + 1, gb.size - 1), min(ic + 1, gc.size - 1)
    return ((1 - fb) * ((1 - fc) * v[ib, ic] + fc * v[ib, ic1])
            + fb * ((1 - fc) * v[ib1, ic] + fc * v[ib1, ic1]))


@njit(cache=True)
def _locate(grid, x: float) -> tuple:
    n = grid.size
    if n == 1 or x <= grid[0]:
        return 0, 0.0
    if x >= grid[n - 1]:
        return n - 1, 0.0
    i = min(int(np.searchsorted(grid, x)) - 1, n - 2)
    return i, (x - grid[i]) / (grid[i + 1] - grid[i])


@njit(cache=True)
def stage_values(r, s_nom, o_nom, ep_nom, n_steps: int, gb, gc, actions, levels, v_next, gb_next, gc_next,
                 q_out) -> None:
    """Backward-pass stage: q_out[ib, ic, a] = stage reward from the nominal state with battery temperature
    gb[ib] and cabin temperature gc[ic] (NaN grid: the nominal value kept) under held action row `a`, plus the
    interpolated next value v_next at the stage's end state (0 when the episode ended)."""
    s, o, ep = np.empty_like(s_nom), np.empty_like(o_nom), np.empty_like(ep_nom)
    probe_o, terms = np.empty_like(o_nom), np.zeros(8)
    action = np.empty(actions.shape[1], dtype=np.float32)
    no_log = np.empty((0, actions.shape[1]), dtype=np.float32)
    for ib in range(gb.size):
        for ic in range(gc.size):
            for a in range(actions.shape[0]):
                _copy(s, s_nom)
                _copy(o, o_nom)
                _copy(ep, ep_nom)
                if not np.isnan(gb[ib]):
                    s[S.battery_temp_c] = gb[ib]
                if not np.isnan(gc[ic]):
                    s[S.cabin_temp_c] = gc[ic]
                for j in range(action.size):
                    action[j] = actions[a, j]
                total, done = run_stage(r, s, o, probe_o, ep, terms, action, n_steps, levels, False, no_log, 0)
                if not done:
                    total += interp2(v_next, gb_next, gc_next, s[S.battery_temp_c], s[S.cabin_temp_c])
                q_out[ib, ic, a] = total
