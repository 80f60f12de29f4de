"""PMSM traction motor with generator mode: torque envelope and a 2-D loss map over both quadrants.

The map is built from a physical loss model (copper ~ T^2, iron ~ w^1.5, windage ~ w^3, inverter fixed
+ proportional; coefficients in `MotorParams`). The kernel interpolates the LOSS map (W) bilinearly;
this is the same information as an efficiency map but stays finite at zero torque. Efficiency
follows: motoring P_elec = P_mech / eta, generating P_elec = P_mech * eta (P_mech < 0),
i.e. P_elec = P_mech + P_loss in both quadrants. Torque > 0 motoring, < 0 generating.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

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
