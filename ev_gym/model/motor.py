"""PMSM traction motor with generator mode: torque envelope and a 2-D loss map over both quadrants.

The map is built from a physical loss model (copper ~ T^2, iron ~ w^1.5, windage ~ w^3, inverter fixed
+ proportional; coefficients in `MotorParams`). The kernel interpolates the LOSS map (W) bilinearly;
this is the same information as an efficiency map but stays finite at zero torque. Efficiency
follows: motoring P_elec = P_mech / eta, generating P_elec = P_mech * eta (P_mech < 0),
i.e. P_elec = P_mech + P_loss in both quadrants. Torque > 0 motoring, < 0 generating.

Kernel stage: `motor_power` (motor speed, mechanical, loss and electrical power at the step's mean speed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ev_gym.model.layout import O, P
from ev_gym.model.lookup import axis, interp2, interp2_row
from ev_gym.model.params import MotorParams


def loss_w(params: MotorParams, omega_radps, torque_nm):
    """Physical loss model (W) for arrays or scalars of rotor speed (rad/s) and torque (Nm)."""
    w = np.abs(np.asarray(omega_radps, dtype=float))
    t = np.asarray(torque_nm, dtype=float)
    mech_w = np.abs(t * w)
    active = np.abs(t) > 1e-9
    total = (params.copper_loss_w_per_nm2 * t * t
             + params.iron_loss_w_per_radps1p5 * w**1.5
             + params.windage_loss_w_per_radps3 * w**3
             + np.where(active, params.inverter_fixed_loss_w, 0.0)
             + params.inverter_loss_frac * mech_w)
    return params.loss_factor * total


@njit(cache=True)
def max_torque_nm(omega_radps: float, torque_max_nm: float, power_max_w: float, speed_max_radps: float) -> float:
    """Envelope magnitude (Nm): constant torque up to base speed, constant power above, 0 beyond max."""
    w = abs(omega_radps)
    if w >= speed_max_radps:
        return 0.0
    if w * torque_max_nm <= power_max_w:
        return torque_max_nm
    return power_max_w / w


@dataclass(frozen=True, slots=True)
class LossMap:
    """Loss (W) on a regular grid: `loss_w[i_speed, i_torque]`, speed 0..max, torque -T..+T."""

    speed_grid_radps: np.ndarray
    torque_grid_nm: np.ndarray
    loss_w: np.ndarray

    def efficiency_frac(self) -> np.ndarray:
        """Efficiency map (-) in both quadrants; NaN where the envelope excludes the point or T*w = 0."""
        w, t = np.meshgrid(self.speed_grid_radps, self.torque_grid_nm, indexing="ij")
        mech = t * w
        with np.errstate(divide="ignore", invalid="ignore"):
            eta = np.where(mech > 0, mech / (mech + self.loss_w), (-mech - self.loss_w) / -mech)
        return np.where(mech == 0, np.nan, eta)


def build_loss_map(params: MotorParams) -> LossMap:
    """Tabulate the loss model on the map grid (the map the kernel uses)."""
    speeds = np.linspace(0.0, params.speed_max_radps, params.map_n_speed)
    torque_abs = max(params.torque_max_nm, params.regen_torque_max_nm)
    torques = np.linspace(-torque_abs, torque_abs, params.map_n_torque)
    w, t = np.meshgrid(speeds, torques, indexing="ij")
    return LossMap(speeds, torques, loss_w(params, w, t))


def efficiency_frac(params: MotorParams, omega_radps, torque_nm):
    """Efficiency from the loss model (-): motoring P_mech/P_elec, generating P_elec/P_mech."""
    mech = np.asarray(torque_nm, dtype=float) * np.asarray(omega_radps, dtype=float)
    loss = loss_w(params, omega_radps, torque_nm)
    return np.where(mech >= 0, mech / (mech + loss), (-mech - loss) / -mech)


@njit(cache=True)
def motor_loss_w(p, tab, omega_radps: float, torque_nm: float) -> float:
    """Loss-map value (W) at (speed, torque); the map spans the whole envelope."""
    m = P.loss_map
    value, _ = interp2(tab, int(p[m.offset]), abs(omega_radps), p[m.speed0_radps], p[m.speed_step_radps],
                       int(p[m.n_speed]), torque_nm, p[m.torque0_nm], p[m.torque_step_nm], int(p[m.n_torque]))
    return value


@njit(cache=True)
def motor_elec_power_w(p, tab, omega_radps: float, torque_nm: float) -> float:
    """Electrical input power (W) = mechanical + losses; negative when generating net power."""
    if torque_nm == 0.0 and omega_radps == 0.0:
        return 0.0
    return torque_nm * omega_radps + motor_loss_w(p, tab, omega_radps, torque_nm)


@njit(cache=True)
def loss_map_speed_axis(p, omega_radps: float):
    """The loss map's speed axis located at |omega| (for `motor_elec_power_on_axis_w`)."""
    m = P.loss_map
    return axis(abs(omega_radps), p[m.speed0_radps], p[m.speed_step_radps], int(p[m.n_speed]))


@njit(cache=True)
def motor_elec_power_on_axis_w(p, tab, omega_radps: float, speed_axis, torque_nm: float) -> float:
    """`motor_elec_power_w` with the speed axis located once (`loss_map_speed_axis`): the same arithmetic."""
    if torque_nm == 0.0 and omega_radps == 0.0:
        return 0.0
    m = P.loss_map
    iy, fy, cy = speed_axis
    value, _ = interp2_row(tab, int(p[m.offset]), iy, fy, cy, torque_nm, p[m.torque0_nm], p[m.torque_step_nm],
                           int(p[m.n_torque]))
    return torque_nm * omega_radps + value


@njit(cache=True)
def wheel_force_from_motor_n(p, torque_nm: float) -> float:
    """Force at the tyres (N) of a motor torque: x eta when motoring, / eta when generating."""
    v = P.vehicle
    if torque_nm >= 0.0:
        return torque_nm * p[v.overall_ratio] * p[v.diff_efficiency_frac] / p[v.tyre_radius_m]
    return torque_nm * p[v.overall_ratio] / (p[v.diff_efficiency_frac] * p[v.tyre_radius_m])


@njit(cache=True)
def motor_torque_for_wheel_force_nm(p, force_n: float) -> float:
    """Inverse of `wheel_force_from_motor_n` (Nm)."""
    v = P.vehicle
    if force_n >= 0.0:
        return force_n * p[v.tyre_radius_m] / (p[v.overall_ratio] * p[v.diff_efficiency_frac])
    return force_n * p[v.tyre_radius_m] * p[v.diff_efficiency_frac] / p[v.overall_ratio]


@njit(cache=True)
def motor_power(p, tab, s, o) -> None:
    """Stage: motor speed at the mean vehicle speed, mechanical, loss and electrical power, differential loss."""
    v = P.vehicle
    omega = o[O.mean_speed_mps] * p[v.overall_ratio] / p[v.tyre_radius_m]
    t_m = o[O.motor_torque_nm]
    p_mech = t_m * omega
    p_loss = 0.0 if o[O.driver_hold] > 0.5 else motor_loss_w(p, tab, omega, t_m)
    o[O.motor_speed_radps] = omega
    o[O.power_motor_mech_w], o[O.power_motor_loss_w], o[O.power_motor_elec_w] = p_mech, p_loss, p_mech + p_loss
    o[O.power_diff_loss_w] = p_mech - o[O.power_wheel_w]
