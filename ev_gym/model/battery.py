"""Battery pack: first-order RC equivalent circuit, coulomb-counted SOC (pure njit functions).

Current i > 0 on DISCHARGE. Terminal voltage v = OCV - v_rc - R0 i. The RC branch is discretised
exactly under a zero-order hold of i over the step: v_rc' = v_rc e^(-dt/tau) + R1 i (1 - e^(-dt/tau)).
Over a step the MEAN of v_rc is affine in i: mean = offset + slope * i, which gives an exact
quadratic for the current that delivers a requested mean terminal power.

Kernel stages: `battery_source` (tables at the state: OCV, R0, R1, C1; the step's effective source voltage and
resistance), `battery_current` (current for the mean terminal power, voltage, losses, end-of-step v_rc and SOC),
`battery_advance` (state and counters).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ev_gym.model.layout import BATTERY_SLICE, CELL_TABLES, O, P, S
from ev_gym.model.lookup import interp2, interp2_three

_TABLES_START, _TABLES_STOP = BATTERY_SLICE.start, BATTERY_SLICE.stop  # ints: numba folds them


@njit(cache=True)
def rc_step_v(v_rc_v: float, current_a: float, r1_ohm: float, c1_f: float, dt_s: float) -> float:
    """RC-branch voltage after dt (V), exact for a constant current over the step."""
    decay = math.exp(-dt_s / (r1_ohm * c1_f))
    return v_rc_v * decay + r1_ohm * current_a * (1.0 - decay)


@njit(cache=True)
def rc_mean_coeffs(v_rc_v: float, r1_ohm: float, c1_f: float, dt_s: float):
    """(offset_v, slope_ohm, decay) with mean v_rc over the step = offset + slope * i and
    decay = exp(-dt/tau), so that v_rc at the end of the step = v_rc * decay + R1 i (1 - decay)."""
    x = dt_s / (r1_ohm * c1_f)
    decay = math.exp(-x)
    g = (1.0 - decay) / x if x > 1e-9 else 1.0 - 0.5 * x
    return v_rc_v * g, r1_ohm * (1.0 - g), decay


@njit(cache=True)
def terminal_voltage_v(ocv_v: float, v_rc_v: float, current_a: float, r0_ohm: float) -> float:
    """Terminal voltage OCV - v_rc - R0 i (V)."""
    return ocv_v - v_rc_v - r0_ohm * current_a


@njit(cache=True)
def current_for_power_a(power_w: float, source_v: float, r_ohm: float):
    """Current (A) drawing `power_w` from a source `source_v` behind `r_ohm`: P = i (E - R i).

    Returns (current_a, feasible). Beyond the maximum transferable power E^2/(4R) the current of
    maximum power is returned with feasible = False.
    """
    disc = source_v * source_v - 4.0 * r_ohm * power_w
    if disc < 0.0:
        return source_v / (2.0 * r_ohm), False
    return 2.0 * power_w / (source_v + math.sqrt(disc)), True


@njit(cache=True)
def power_limit_w(source_v: float, r_ohm: float, voltage_limit_v: float, current_limit_a: float) -> float:
    """Feedforward power limit P = I*E - I^2*R with I = (E - V_lim)/R bounded by the current limit (W).

    Discharge: V_lim = V_min, current_limit > 0, result >= 0. Charge: V_lim = V_max, current_limit < 0,
    result <= 0.
    """
    current = (source_v - voltage_limit_v) / r_ohm
    if current_limit_a >= 0.0:
        current = min(max(current, 0.0), current_limit_a)
    else:
        current = max(min(current, 0.0), current_limit_a)
    return current * source_v - current * current * r_ohm


@njit(cache=True)
def cell_parameters(tab, p_off, temp_c: float, soc: float):
    """(ocv_v, r0_ohm, r1_ohm, c1_f, clamp_flags) from packed tables; `p_off` = p[layout.BATTERY_SLICE]."""
    c = CELL_TABLES
    ocv, f1 = interp2(tab, int(p_off[c.ocv_offset]), temp_c, p_off[c.ocv_temp0_c], p_off[c.ocv_temp_step_c],
                      int(p_off[c.ocv_n_temp]), soc, p_off[c.ocv_soc0], p_off[c.ocv_soc_step], int(p_off[c.ocv_n_soc]))
    r0, r1, c1, f2 = interp2_three(tab, int(p_off[c.r0_offset]), int(p_off[c.r1_offset]), int(p_off[c.c1_offset]),
                                   temp_c, p_off[c.rc_temp0_c], p_off[c.rc_temp_step_c], int(p_off[c.rc_n_temp]), soc,
                                   p_off[c.rc_soc0], p_off[c.rc_soc_step], int(p_off[c.rc_n_soc]))
    return ocv, r0, r1, c1, f1 | f2


@njit(cache=True)
def battery_source(p, tab, s, o) -> None:
    """Stage: cell tables at the state (temperature, SOC; clamp flags), the exact RC mean over the step and the
    effective source: mean terminal voltage = source_voltage_v - r_eff_ohm x current."""
    ocv, r0, r1, c1, clamp = cell_parameters(tab, p[_TABLES_START:_TABLES_STOP], s[S.battery_temp_c], s[S.soc])
    vrc_off, r_rc, decay = rc_mean_coeffs(s[S.v_rc_v], r1, c1, o[O.dt_s])
    o[O.ocv_v], o[O.r0_ohm], o[O.r1_ohm], o[O.c1_f], o[O.r_int_ohm] = ocv, r0, r1, c1, r0 + r1
    o[O.clamp_flags] = float(clamp)
    o[O.rc_mean_offset_v], o[O.rc_mean_slope_ohm], o[O.rc_decay_frac] = vrc_off, r_rc, decay
    o[O.source_voltage_v], o[O.r_eff_ohm] = ocv - vrc_off, r0 + r_rc


@njit(cache=True)
def battery_current(p, tab, s, o) -> None:
    """Stage: current delivering the mean terminal power (motor + battery loads), terminal voltage and power,
    losses, and the end-of-step v_rc and SOC (coulomb counting). Beyond the transferable power the current of
    maximum power flows and the shortfall is `unmet_power_w`."""
    p_term = o[O.power_motor_elec_w] + o[O.battery_loads_w]
    source_v, r_eff, r0 = o[O.source_voltage_v], o[O.r_eff_ohm], o[O.r0_ohm]
    current, feasible = current_for_power_a(p_term, source_v, r_eff)
    o[O.unmet_power_w] = 0.0 if feasible else p_term - current * (source_v - r_eff * current)
    o[O.battery_power_infeasible] = 0.0 if feasible else 1.0
    vrc_mean = o[O.rc_mean_offset_v] + o[O.rc_mean_slope_ohm] * current
    v_term = o[O.ocv_v] - vrc_mean - r0 * current
    decay, dt_s = o[O.rc_decay_frac], o[O.dt_s]
    o[O.battery_current_a], o[O.battery_voltage_v], o[O.v_rc_mean_v] = current, v_term, vrc_mean
    o[O.battery_power_w] = v_term * current
    o[O.battery_chem_power_w] = o[O.ocv_v] * current
    o[O.battery_loss_w] = r0 * current * current + vrc_mean * current
    o[O.v_rc_v] = s[S.v_rc_v] * decay + o[O.r1_ohm] * current * (1.0 - decay)
    o[O.soc] = s[S.soc] - current * dt_s / p[P.battery.pack_capacity_as]


@njit(cache=True)
def battery_advance(p, s, o) -> None:
    """State: end-of-step v_rc and SOC; counts table clamps (temperature, SOC) and infeasible power steps."""
    s[S.v_rc_v], s[S.soc] = o[O.v_rc_v], o[O.soc]
    clamp = int(o[O.clamp_flags])
    if clamp & 1:
        s[S.n_clamp_temp] += 1.0
    if clamp & 2:
        s[S.n_clamp_soc] += 1.0
    if o[O.battery_power_infeasible] > 0.5:
        s[S.n_unmet] += 1.0


@njit(cache=True)
def _current_profile_loop(tab, p_off, current_a, dt_s, soc0, temp_c, capacity_as, out):
    soc, v_rc = soc0, 0.0
    for k in range(current_a.size):
        ocv, r0, r1, c1, _ = cell_parameters(tab, p_off, temp_c, soc)
        i = current_a[k]
        out[k, 0] = terminal_voltage_v(ocv, v_rc, i, r0)
        out[k, 1], out[k, 2], out[k, 3] = soc, v_rc, ocv
        v_rc = rc_step_v(v_rc, i, r1, c1, dt_s)
        soc -= i * dt_s / capacity_as


def simulate_current_profile(tables, current_a, dt_s: float, soc0: float, temp_c: float,
                             capacity_ah: float) -> dict[str, np.ndarray]:
    """Cell (or pack) response to a current profile (A, > 0 discharge) at a fixed temperature (degC).

    Uses the same lookups and RC functions as the vehicle kernel; `tables` is a `CellTables`.
    Voltage at sample k is evaluated with the state at the start of that sample (V, at table level).
    Returns arrays `voltage_v`, `soc`, `v_rc_v`, `ocv_v`.
    """
    from ev_gym.model.pack import battery_lookup_offsets, pack_cell_tables

    tab, p_all = pack_cell_tables(tables)
    current = np.ascontiguousarray(current_a, dtype=np.float64)
    out = np.empty((current.size, 4))
    _current_profile_loop(tab, battery_lookup_offsets(p_all), current, float(dt_s), float(soc0), float(temp_c),
                          capacity_ah * 3600.0, out)
    return {"voltage_v": out[:, 0], "soc": out[:, 1], "v_rc_v": out[:, 2], "ocv_v": out[:, 3]}
