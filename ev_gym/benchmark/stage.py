"""Compiled stage runs for the hindsight optimum and the MPC: the env's own step (`observation.advance`, which
calls `ev_gym.model.kernel.step`) over a stage, with a per-step oracle inside. No physics here.

A *stage* is `n_steps` env steps from a held row (battery-heater and cabin-heater shares; regen 1). On a
*plating-risk* driving step (full regen at the held heaters would charge the battery above its plating-free
current, found with the kernel's probe) `oracle_step` chooses the step's action first: among the regen levels
and the two "kink" shares at which the charge current equals the plating-free current (tasks with a regen
column), each with the heaters held or boosted to full (a heater absorbs regen power the cold battery must not
take), the best step reward + the DP's marginal value of the heat it stores (`lam_b`, `lam_c` per K; 0 = the
greedy one-step oracle). Elsewhere the held row with full regen is applied: with lam = 0 it is the exact argmax
(more regen only recovers more energy and nothing plates; a boost only costs energy), which tests/test_optimum.py
checks against trying every candidate at every step.

Actions are float32 env actions in [-1, 1]: the oracle evaluates them through `action_to_controls` exactly as
`env.step` does, so a replay of the logged actions through the env reproduces the stage rewards bit for bit.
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
def _boost(r, action, held, combo: int) -> None:
    """Heater columns of `action` for boost combo 0 (held), 1 (battery heater full), 2 (cabin heater full),
    3 (both full); columns the task does not have stay as held."""
    if r.heater_col >= 0:
        action[r.heater_col] = np.float32(1.0) if combo in (1, 3) else held[r.heater_col]
    if r.cabin_col >= 0:
        action[r.cabin_col] = np.float32(1.0) if combo in (2, 3) else held[r.cabin_col]


@njit(cache=True)
def oracle_step(r, s, o, probe_o, ep, terms, action, levels, brute: bool, lam_b: float, lam_c: float,
                held, sc_s, sc_o, sc_ep):
    """One env step from the held row `held`; on a plating-risk driving step (full regen would charge above
    the plating-free current) the step's action is chosen first among the candidates: the regen `levels` and
    the two kink shares (tasks with a regen column) x the heaters held / boosted to full (a heater absorbs
    regen power the cold battery must not take). Score = step reward + lam_b x (battery temperature change)
    + lam_c x (cabin temperature change): the DP's marginal values of stored heat (0: the greedy oracle).
    `action` receives the applied action. `brute`: treat every driving step as a risk step (for the test).
    Returns (reward, terminated, truncated)."""
    for j in range(action.size):
        action[j] = held[j]
    col = r.regen_col
    if col >= 0:
        action[col] = np.float32(1.0)
    if ep[E.k] < ep[E.n_pre] or (col < 0 and r.heater_col < 0 and r.cabin_col < 0):
        return _advance_action(r, s, o, ep, terms, action)
    full_a = _charge_current_a(r, s, probe_o, ep, action)
    allowed_a = allowed_charge_current_a(r.plating_temp_c, r.plating_c_rate, s[S.battery_temp_c],
                                         r.g[G.capacity_ah])
    if not (brute or full_a > allowed_a):
        return _advance_action(r, s, o, ep, terms, action)
    _copy(sc_s, s)
    _copy(sc_o, o)
    _copy(sc_ep, ep)
    tb0, tc0 = s[S.battery_temp_c], s[S.cabin_temp_c]
    best_score = -np.inf
    best = np.empty(action.size, dtype=np.float32)
    n_combo = 4 if (r.heater_col >= 0 or r.cabin_col >= 0) else 1
    for combo in range(n_combo):
        if (combo == 1 and r.heater_col < 0) or (combo == 2 and r.cabin_col < 0) or \
                (combo == 3 and (r.heater_col < 0 or r.cabin_col < 0)):
            continue
        _boost(r, action, held, combo)
        n_regen = 1
        k1, k2 = np.float32(1.0), np.float32(1.0)
        if col >= 0:
            action[col] = np.float32(1.0)
            n_regen = levels.size + 2
            combo_a = _charge_current_a(r, s, probe_o, ep, action)
            if combo_a > allowed_a:
                k1, k2 = _kink_action(r, s, probe_o, ep, action, combo_a, allowed_a)
        for i in range(n_regen):
            if col >= 0:
                action[col] = levels[i] if i < levels.size else (k1 if i == levels.size else k2)
            rew, _, _ = _advance_action(r, s, o, ep, terms, action)
            score = rew + lam_b * (s[S.battery_temp_c] - tb0) + lam_c * (s[S.cabin_temp_c] - tc0)
            _copy(s, sc_s)
            _copy(o, sc_o)
            _copy(ep, sc_ep)
            if score > best_score + 1e-12:
                best_score = score
                for j in range(action.size):
                    best[j] = action[j]
    for j in range(action.size):
        action[j] = best[j]
    return _advance_action(r, s, o, ep, terms, action)


@njit(cache=True)
def run_stage(r, s, o, probe_o, ep, terms, held, n_steps: int, levels, brute: bool, lam_b: float, lam_c: float,
              log, log_at: int):
    """`n_steps` oracle steps from the held row `held`. `log` (steps x actions, float32; size 0: none) receives
    each step's applied action from row `log_at`. Returns (stage reward, episode over)."""
    sc_s, sc_o, sc_ep = np.empty_like(s), np.empty_like(o), np.empty_like(ep)
    action = np.empty_like(held)
    total = 0.0
    for i in range(n_steps):
        rew, te, tr = oracle_step(r, s, o, probe_o, ep, terms, action, levels, brute, lam_b, lam_c, held, sc_s,
                                  sc_o, sc_ep)
        total += rew
        if log.shape[0] > 0:
            for j in range(action.size):
                log[log_at + i, j] = action[j]
        if te or tr:
            return total, True
    return total, False


@njit(cache=True)
def slopes(v, gb, gc, xb: float, xc: float) -> tuple:
    """(dV/d battery temp, dV/d cabin temp) of the interpolated value at (xb, xc) (per K, central difference
    over 0.5 K; 0 along a one-point axis)."""
    h = 0.25
    db = 0.0 if gb.size == 1 else (interp2(v, gb, gc, xb + h, xc) - interp2(v, gb, gc, xb - h, xc)) / (2 * h)
    dc = 0.0 if gc.size == 1 else (interp2(v, gb, gc, xb, xc + h) - interp2(v, gb, gc, xb, xc - h)) / (2 * h)
    return db, dc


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
                lam_b, lam_c = slopes(v_next, gb_next, gc_next, s[S.battery_temp_c], s[S.cabin_temp_c])
                total, done = run_stage(r, s, o, probe_o, ep, terms, action, n_steps, levels, False, lam_b, lam_c,
                                        no_log, 0)
                if not done:
                    total += interp2(v_next, gb_next, gc_next, s[S.battery_temp_c], s[S.cabin_temp_c])
                q_out[ib, ic, a] = total
