"""Compiled stage runs for the hindsight optimum and the MPC: the env's own step (`core.advance`, which calls
`ev_gym.model.kernel.step`) over a stage, with a per-step oracle inside. No physics here.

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

from ev_gym.envs.core import W_EP, W_O, W_PO, W_PU, W_S, W_T, W_U, E, EnvBuffers, G, advance, apply_controls
from ev_gym.model.kernel import probe_charge_current_a
from ev_gym.model.layout import N_INPUT, N_OUT, O, S, U
from ev_gym.model.plating import allowed_charge_current_a

W_S0 = int(W_S.start)   # the state's offset in a sub-env buffer
# part boundaries of a sub-env buffer (core.W_*), as ints: numba reads them as constants
(S0, S1), (O0, O1), (PO0, PO1), (EP0, EP1), (U0, U1), (PU0, PU1), (T0, T1) = (
    (int(sl.start), int(sl.stop)) for sl in (W_S, W_O, W_PO, W_EP, W_U, W_PU, W_T))


@njit(cache=True)
def views(w) -> EnvBuffers:
    """`core.buffers` for this module's reference-counted code: the parts of a sub-env buffer as views (the
    env's `buffers` is compiled for its non-allocating callers; its views must not outlive them here)."""
    return EnvBuffers(w[S0:S1], w[O0:O1], w[PO0:PO1], w[EP0:EP1], w[U0:U1], w[PU0:PU1], w[T0:T1])


@njit(cache=True)
def _copy(dst, src) -> None:
    for i in range(src.size):
        dst[i] = src[i]


@njit(cache=True)
def _charge_current_a(r, e, action, pu, po) -> float:
    """Charge current (A, >= 0) of the next driving step with `action` (kernel probe on the scratch inputs `pu`
    and record `po`; the state is not advanced)."""
    _copy(pu, e.u)
    apply_controls(r.g, pu, action)
    j = int(e.ep[E.offset] + e.ep[E.k] - e.ep[E.n_pre])
    pu[U.target_now_mps], pu[U.target_next_mps] = r.target_mps[j], r.target_mps[j + 1]
    pu[U.grade_rad], pu[U.grid_supply] = r.grade_rad[j], 0.0
    return probe_charge_current_a(r.p, r.tab, e.s, pu, po)


@njit(cache=True)
def _signed_charge_a(r, e, action, pu, po) -> float:
    """Charge current (A, < 0 when the loads exceed the regen power) of a braking step with `action` (probe)."""
    _charge_current_a(r, e, action, pu, po)
    return -po[O.battery_current_a]


@njit(cache=True)
def _secant(s0: float, c0: float, s1: float, c1: float, target: float) -> float:
    """Share in [0, 1] on the line through (s0, c0), (s1, c1) where the current is `target`."""
    if abs(c1 - c0) < 1e-9:
        return min(max(s1, 0.0), 1.0)
    return min(max(s0 + (target - c0) * (s1 - s0) / (c1 - c0), 0.0), 1.0)


@njit(cache=True)
def _kink_action(r, e, action, full_a: float, allowed_a: float, pu, po) -> tuple:
    """Two env actions near the regen share at which the charge current equals `allowed_a` (the loads drawn
    from the battery shift the current): secants from full regen through the probe at allowed / full, then
    through the first secant's share."""
    col = int(r.g[G.regen_col])
    share0 = allowed_a / full_a
    action[col] = np.float32(2.0 * share0 - 1.0)
    c0 = _signed_charge_a(r, e, action, pu, po)
    share1 = _secant(share0, c0, 1.0, full_a, allowed_a)
    action[col] = np.float32(2.0 * share1 - 1.0)
    c1 = _signed_charge_a(r, e, action, pu, po)
    share2 = _secant(share0, c0, share1, c1, allowed_a)
    return np.float32(2.0 * share1 - 1.0), np.float32(2.0 * share2 - 1.0)


@njit(cache=True)
def _boost(g, action, held, combo: int) -> None:
    """Heater columns of `action` for boost combo 0 (held), 1 (battery heater full), 2 (cabin heater full),
    3 (both full); columns the task does not have stay as held."""
    heater_col, cabin_col = int(g[G.battery_heater_col]), int(g[G.cabin_heater_col])
    if heater_col >= 0:
        action[heater_col] = np.float32(1.0) if combo in (1, 3) else held[heater_col]
    if cabin_col >= 0:
        action[cabin_col] = np.float32(1.0) if combo in (2, 3) else held[cabin_col]


@njit(cache=True)
def oracle_step(r, w, e, action, levels, brute: bool, lam, held, sc_w, pu, po):
    """One env step of the buffer `w` (views `e`) from the held row `held`; on a plating-risk driving step (full
    regen would charge above the plating-free current) the step's action is chosen first among the candidates:
    the regen `levels` and the two kink shares (tasks with a regen column) x the heaters held / boosted to full
    (a heater absorbs regen power the cold battery must not take). Score = step reward + lam[0] x (battery
    temperature change) + lam[1] x (cabin temperature change) + lam[2] x (SOC change): the DP's marginal values
    of stored heat and charge (0: the greedy oracle). `action` receives the applied action. `brute`: every
    driving step is a risk step (for the test). `sc_w`, `pu`, `po`: scratch. Returns (reward, terminated, truncated)."""
    g = r.g
    col, heater_col, cabin_col = int(g[G.regen_col]), int(g[G.battery_heater_col]), int(g[G.cabin_heater_col])
    _copy(action, held)
    if col >= 0:
        action[col] = np.float32(1.0)
    if e.ep[E.k] < e.ep[E.n_pre] or (col < 0 and heater_col < 0 and cabin_col < 0):
        return advance(r, e, action)
    full_a = _charge_current_a(r, e, action, pu, po)
    allowed_a = allowed_charge_current_a(r.plating_temp_c, r.plating_c_rate, e.s[S.battery_temp_c], g[G.capacity_ah])
    if not (brute or full_a > allowed_a):
        return advance(r, e, action)
    _copy(sc_w, w)
    tb0, tc0, soc0 = e.s[S.battery_temp_c], e.s[S.cabin_temp_c], e.s[S.soc]
    best_score = -np.inf
    best = np.empty(action.size, dtype=np.float32)
    for combo in range(4):
        if (combo == 1 and heater_col < 0) or (combo == 2 and cabin_col < 0) or \
                (combo == 3 and (heater_col < 0 or cabin_col < 0)):
            continue
        _boost(g, action, held, combo)
        n_regen = 1
        k1, k2 = np.float32(1.0), np.float32(1.0)
        if col >= 0:
            action[col] = np.float32(1.0)
            n_regen = levels.size + 2
            combo_a = _charge_current_a(r, e, action, pu, po)
            if combo_a > allowed_a:
                k1, k2 = _kink_action(r, e, action, combo_a, allowed_a, pu, po)
        for i in range(n_regen):
            if col >= 0:
                action[col] = levels[i] if i < levels.size else (k1 if i == levels.size else k2)
            rew, _, _ = advance(r, e, action)
            score = rew + lam[0] * (e.s[S.battery_temp_c] - tb0) + lam[1] * (e.s[S.cabin_temp_c] - tc0) \
                + lam[2] * (e.s[S.soc] - soc0)
            _copy(w, sc_w)
            if score > best_score + 1e-12:
                best_score = score
                _copy(best, action)
    _copy(action, best)
    return advance(r, e, action)


@njit(cache=True)
def run_stage(r, w, held, n_steps: int, levels, brute: bool, lam, log, log_at: int):
    """`n_steps` oracle steps of the sub-env buffer `w` (`core.buffers` layout, advanced in place) from the held
    row `held`, the oracle's values `lam` (`oracle_step`). `log` (steps x actions, float32; size 0: none)
    receives each step's applied action from row `log_at`. Returns (stage reward, episode over)."""
    e = views(w)
    sc_w, pu, po = np.empty_like(w), np.empty(N_INPUT), np.empty(N_OUT)
    action = np.empty_like(held)
    total = 0.0
    for i in range(n_steps):
        rew, te, tr = oracle_step(r, w, e, action, levels, brute, lam, held, sc_w, pu, po)
        total += rew
        if log.shape[0] > 0:
            for j in range(action.size):
                log[log_at + i, j] = action[j]
        if te or tr:
            return total, True
    return total, False


@njit(cache=True)
def slow_states(w) -> tuple:
    """(battery temperature, cabin temperature) of a sub-env buffer, degC (the state is its first part)."""
    return w[W_S0 + S.battery_temp_c], w[W_S0 + S.cabin_temp_c]


@njit(cache=True)
def value(vals, gb, gc, ref, w) -> float:
    """The DP value at the state of buffer `w`: `vals[0]` interpolated on the (battery, cabin) grid plus the
    first-order terms of the slow states off the grid, `vals[2]` (dV/dSOC) x (SOC - ref[1]) and, on a one-point
    battery axis, `vals[1]` (dV/d battery temp, per K) x (battery temp - ref[0])."""
    xb, xc = slow_states(w)
    out = interp2(vals[0], gb, gc, xb, xc) + interp2(vals[2], gb, gc, xb, xc) * (w[W_S0 + S.soc] - ref[1])
    if gb.size == 1:
        out += interp2(vals[1], gb, gc, xb, xc) * (xb - ref[0])
    return out


@njit(cache=True)
def lambdas(vals, gb, gc, ref, w, lam) -> None:
    """The value's marginals at the state of `w` into `lam`: (per K battery temp, per K cabin temp, per unit
    SOC); along a grid axis a central difference over 0.5 K, else the first-order term (`value`)."""
    xb, xc = slow_states(w)
    h = 0.25
    if gb.size == 1:
        lam[0] = interp2(vals[1], gb, gc, xb, xc)
    else:
        lam[0] = (interp2(vals[0], gb, gc, xb + h, xc) - interp2(vals[0], gb, gc, xb - h, xc)) / (2 * h)
    lam[1] = 0.0 if gc.size == 1 else (interp2(vals[0], gb, gc, xb, xc + h)
                                       - interp2(vals[0], gb, gc, xb, xc - h)) / (2 * h)
    lam[2] = interp2(vals[2], gb, gc, xb, xc)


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
def stage_values(r, w_nom, n_steps: int, gb, gc, actions, scales, levels, vals_next, gb_next, gc_next, ref_next,
                 d_soc: float, d_battery_k: float, out) -> None:
    """Backward-pass stage. From the nominal buffer `w_nom` with battery temperature gb[ib] and cabin temperature
    gc[ic] (NaN grid: the nominal value kept), each stage action (held row x the oracle's values, the next
    value's marginals `lambdas` times each of `scales`): stage reward + the next value (`value` of `vals_next`,
    0 when the episode ended). out[0, ib, ic] = the best action's, out[2] its derivative by the start SOC and, on
    a one-point battery axis, out[1] by the start battery temperature (finite differences of the best action's
    run, steps `d_soc` and `d_battery_k` (K); the envelope theorem: the action is held)."""
    w0, w = np.empty_like(w_nom), np.empty_like(w_nom)
    action = np.empty(actions.shape[1], dtype=np.float32)
    no_log = np.empty((0, actions.shape[1]), dtype=np.float32)
    lam, lam_a, lam_best = np.empty(3), np.empty(3), np.empty(3)
    out[1] = 0.0
    for ib in range(gb.size):
        for ic in range(gc.size):
            _copy(w0, w_nom)
            if not np.isnan(gb[ib]):
                w0[W_S0 + S.battery_temp_c] = gb[ib]
            if not np.isnan(gc[ic]):
                w0[W_S0 + S.cabin_temp_c] = gc[ic]
            lambdas(vals_next, gb_next, gc_next, ref_next, w0, lam)
            best, best_q = 0, -np.inf
            for a in range(actions.shape[0]):
                for m in range(scales.size):
                    for j in range(3):
                        lam_a[j] = lam[j] * scales[m]
                    q = _row_value(r, w0, w, actions, a, action, n_steps, levels, lam_a, vals_next, gb_next,
                                   gc_next, ref_next, no_log)
                    if q > best_q:
                        best, best_q = a, q
                        _copy(lam_best, lam_a)
            out[0, ib, ic] = best_q
            for layer, index, step in ((2, S.soc, d_soc), (1, S.battery_temp_c, d_battery_k)):
                if layer == 1 and gb.size > 1:
                    continue
                w0[W_S0 + index] += step
                q = _row_value(r, w0, w, actions, best, action, n_steps, levels, lam_best, vals_next, gb_next,
                               gc_next, ref_next, no_log)
                w0[W_S0 + index] -= step
                out[layer, ib, ic] = (q - best_q) / step


@njit(cache=True)
def _row_value(r, w0, w, actions, a, action, n_steps, levels, lam, vals_next, gb_next, gc_next, ref_next,
               no_log) -> float:
    """Stage reward + next value of held row `a` from the buffer `w0` (`w`, `action`: scratch)."""
    _copy(w, w0)
    for j in range(action.size):
        action[j] = actions[a, j]
    total, done = run_stage(r, w, action, n_steps, levels, False, lam, no_log, 0)
    return total if done else total + value(vals_next, gb_next, gc_next, ref_next, w)
