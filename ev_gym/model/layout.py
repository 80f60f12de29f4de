"""Flat layouts of the kernel's parameter vector, tables, state and per-step outputs.

The kernel takes plain float64 arrays (fast to pass from Python and to batch); this module is the
one place that maps the parameter dataclasses onto them. Tables are packed at PACK level:
OCV x Ns, R x Ns/Np x resistance_factor, C x Np/Ns / resistance_factor (the study's scaling
rules; the calibration factor keeps the RC time constant).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ev_gym.model.motor import build_loss_map
from ev_gym.model.params import ModelConfig
from ev_gym.model.tables import OCV_COLS, RC_COLS, CellTables, Grid2D, load_cell_tables
from ev_gym.model.vehicle import STANDARD_PRESSURE_PA


def _index(names: str) -> dict[str, int]:
    return {name: i for i, name in enumerate(names.split())}


PARAM = _index("""
mass_kg inertia_factor drag_coeff frontal_area_m2 lift_coeff rolling_f k_s2pm2 ratio tyre_radius_m diff_eff_frac
pressure_pa wind_mps torque_max_nm power_peak_w speed_max_radps regen_power_max_w regen_torque_max_nm
loss_off loss_w0 loss_dw loss_nw loss_t0 loss_dt loss_nt
capacity_as v_min_v v_max_v i_max_dis_a i_max_chg_a
ocv_off ocv_t0 ocv_dt ocv_nt ocv_s0 ocv_ds ocv_ns
r0_off r1_off c1_off rc_t0 rc_dt rc_nt rc_s0 rc_ds rc_ns
thermal_lumped heat_cap_j_per_k ua_w_per_k heater_max_w heater_eff_frac
kp_n_per_mps ki_n_per_m kd_ns2_per_m int_lim_m v_stand_mps
regen_margin_nm lim_kp_w_per_v lim_ki_w_per_vs chg_max_w chg_zero_c chg_slope_w_per_k aux_w
""")
N_PARAM = len(PARAM)

STATE = _index("""
speed_mps soc v_rc_v battery_temp_c pid_int_m pid_prev_err_mps lim_dis_int_vs lim_dis_err_v
lim_chg_int_vs lim_chg_err_v distance_m n_clamp_temp n_clamp_soc n_unmet
""")
N_STATE = len(STATE)

# Per-step outputs: one row of the trace. Powers in W (mean over the step), battery current positive
# on discharge, terminal power positive out of the battery, forces resist motion when positive.
OUT = _index("""
target_speed_mps speed_mps accel_mps2 speed_error_mps grade_rad
force_aero_n force_rolling_n force_grade_n force_inertia_n force_motor_wheel_n force_friction_brake_n
torque_demand_nm motor_torque_nm motor_speed_radps
power_aero_w power_rolling_w power_grade_w power_inertia_w power_wheel_w power_friction_brake_w
power_diff_loss_w power_motor_mech_w power_motor_loss_w power_motor_elec_w power_aux_w power_heater_w
power_grid_w battery_power_w battery_chem_power_w battery_loss_w battery_heat_w
battery_current_a battery_voltage_v ocv_v v_rc_v r0_ohm r1_ohm r_int_ohm soc battery_temp_c
limit_discharge_w limit_charge_w limiter_state regen_available_nm clamp_flags unmet_power_w
""")
N_OUT = len(OUT)


@dataclass(frozen=True, slots=True)
class Packed:
    """A model ready for the kernel: parameter vector `p` and flat table array `tab`."""

    p: np.ndarray
    tab: np.ndarray
    cell_tables: CellTables


def _axis_desc(axis: np.ndarray) -> tuple[float, float, int]:
    step = float(axis[1] - axis[0]) if axis.size > 1 else 1.0
    return float(axis[0]), step, int(axis.size)


def _pad_single(grid: Grid2D) -> Grid2D:
    """A grid with one temperature or SoC point is duplicated so that bilinear lookup works."""
    soc, temp, values = grid.soc_grid, grid.temp_grid_c, dict(grid.values)
    if soc.size == 1:
        soc = np.array([soc[0], soc[0] + 1.0])
        values = {k: np.repeat(v, 2, axis=1) for k, v in values.items()}
    if temp.size == 1:
        temp = np.array([temp[0], temp[0] + 1.0])
        values = {k: np.repeat(v, 2, axis=0) for k, v in values.items()}
    return Grid2D(soc_grid=soc, temp_grid_c=temp, values=values)


BATTERY_SLICE = slice(PARAM["ocv_off"], PARAM["rc_ns"] + 1)  # contiguous battery-table descriptors


def _battery_blocks(cells: CellTables, offset: int, *, ocv_scale: float, r_scale: float,
                    c_scale: float) -> tuple[list[np.ndarray], dict[str, float]]:
    """Flat battery tables (OCV, R0, R1, C1) scaled to pack level, and their descriptors."""
    ocv_grid, rc_grid = _pad_single(cells.ocv), _pad_single(cells.rc)
    blocks = [ocv_scale * ocv_grid.values[OCV_COLS[0]].ravel(), r_scale * rc_grid.values[RC_COLS[0]].ravel(),
              r_scale * rc_grid.values[RC_COLS[1]].ravel(), c_scale * rc_grid.values[RC_COLS[2]].ravel()]
    starts = offset + np.cumsum([0] + [b.size for b in blocks[:-1]])
    values = dict(zip(("ocv_off", "r0_off", "r1_off", "c1_off"), (float(x) for x in starts), strict=True))
    for prefix, grid in (("ocv", ocv_grid), ("rc", rc_grid)):
        values[f"{prefix}_t0"], values[f"{prefix}_dt"], values[f"{prefix}_nt"] = _axis_desc(grid.temp_grid_c)
        values[f"{prefix}_s0"], values[f"{prefix}_ds"], values[f"{prefix}_ns"] = _axis_desc(grid.soc_grid)
    return blocks, values


def battery_lookup_offsets(p: np.ndarray) -> np.ndarray:
    """The battery-table descriptors of a parameter vector, as `battery.cell_parameters` takes them."""
    return p[BATTERY_SLICE]


def pack_cell_tables(cells: CellTables) -> tuple[np.ndarray, np.ndarray]:
    """(tab, p) holding only one cell's tables, unscaled: for cell-level simulation and fitting."""
    blocks, values = _battery_blocks(cells, 0, ocv_scale=1.0, r_scale=1.0, c_scale=1.0)
    p = np.zeros(N_PARAM)
    for key, value in values.items():
        p[PARAM[key]] = value
    return np.concatenate(blocks).astype(np.float64), p


def pack(config: ModelConfig, cell_tables: CellTables | None = None, *,
         pressure_pa: float = STANDARD_PRESSURE_PA, wind_speed_mps: float = 0.0) -> Packed:
    """Map a `ModelConfig` (+ its cell tables) onto the kernel's flat arrays."""
    veh, mot, bat, th, drv, lim = (config.vehicle, config.motor, config.battery, config.thermal,
                                   config.driver, config.limiter)
    cells = cell_tables if cell_tables is not None else load_cell_tables(bat.table_set)
    loss_map = build_loss_map(mot)
    loss_block = loss_map.loss_w.ravel()
    r_scale = bat.resistance_scale * bat.resistance_factor
    battery, battery_values = _battery_blocks(
        cells, loss_block.size, ocv_scale=float(bat.n_series), r_scale=r_scale,
        c_scale=bat.n_parallel / bat.n_series / bat.resistance_factor)
    tab = np.concatenate([loss_block, *battery]).astype(np.float64)

    p = np.zeros(N_PARAM)
    values = {
        "mass_kg": veh.mass_kg, "inertia_factor": veh.inertia_factor, "drag_coeff": veh.drag_coeff,
        "frontal_area_m2": veh.frontal_area_m2, "lift_coeff": veh.lift_coeff, "rolling_f": veh.rolling_coeff_f,
        "k_s2pm2": veh.rolling_coeff_k_s2pm2, "ratio": veh.overall_ratio, "tyre_radius_m": veh.tyre_radius_m,
        "diff_eff_frac": veh.diff_efficiency_frac, "pressure_pa": pressure_pa, "wind_mps": wind_speed_mps,
        "torque_max_nm": mot.torque_max_nm, "power_peak_w": mot.power_peak_w,
        "speed_max_radps": mot.speed_max_radps, "regen_power_max_w": mot.regen_power_max_w,
        "regen_torque_max_nm": mot.regen_torque_max_nm, "loss_off": 0.0,
        "capacity_as": bat.pack_capacity_ah * 3600.0,
        "v_min_v": bat.n_series * bat.cell_voltage_min_v, "v_max_v": bat.n_series * bat.cell_voltage_max_v,
        "i_max_dis_a": bat.n_parallel * bat.cell_current_max_discharge_a,
        "i_max_chg_a": bat.n_parallel * bat.cell_current_max_charge_a,
        "thermal_lumped": 1.0 if th.mode == "lumped" else 0.0, "heat_cap_j_per_k": th.heat_capacity_j_per_k,
        "ua_w_per_k": th.ua_ambient_w_per_k, "heater_max_w": th.heater_power_max_w,
        "heater_eff_frac": th.heater_efficiency_frac, "kp_n_per_mps": drv.kp_n_per_mps, "ki_n_per_m": drv.ki_n_per_m,
        "kd_ns2_per_m": drv.kd_ns2_per_m, "int_lim_m": drv.integral_limit_m, "v_stand_mps": drv.standstill_speed_mps,
        "regen_margin_nm": config.regen.friction_assist_margin_nm, "lim_kp_w_per_v": lim.kp_w_per_v,
        "lim_ki_w_per_vs": lim.ki_w_per_vs, "chg_max_w": lim.charge_power_max_w,
        "chg_zero_c": lim.charge_derate_zero_temp_c, "chg_slope_w_per_k": lim.charge_derate_slope_w_per_k,
        "aux_w": config.aux.power_w, **battery_values,
    }
    for key, value in values.items():
        p[PARAM[key]] = value
    p[PARAM["loss_w0"]], p[PARAM["loss_dw"]], p[PARAM["loss_nw"]] = _axis_desc(loss_map.speed_grid_radps)
    p[PARAM["loss_t0"]], p[PARAM["loss_dt"]], p[PARAM["loss_nt"]] = _axis_desc(loss_map.torque_grid_nm)
    return Packed(p=p, tab=tab, cell_tables=cells)


def initial_state(*, speed_mps: float, soc: float, battery_temp_c: float) -> np.ndarray:
    """Kernel state at rest-equilibrium (RC branch relaxed, controllers reset)."""
    s = np.zeros(N_STATE)
    s[STATE["speed_mps"]], s[STATE["soc"]], s[STATE["battery_temp_c"]] = speed_mps, soc, battery_temp_c
    return s
