"""Braking: the study's rule-based split of a negative torque demand between regeneration and friction.

Kernel stage `braking_split` (study Table 3): regeneration takes the demand down to the limiter's available
regen torque; when that falls more than `regen.friction_assist_margin_nm` short, the friction brakes take the
rest. The agent's `regen_frac` (0..1) scales the regenerative share; the friction brakes take what it leaves.
Torques in Nm (negative = braking), forces at the tyres in N.
"""

from __future__ import annotations

from numba import njit

from ev_gym.model.layout import O, P
from ev_gym.model.motor import wheel_force_from_motor_n
from ev_gym.model.vehicle import grade_force_n


@njit(cache=True)
def braking_split(p, tab, s, o) -> None:
    """Stage: motor torque and motor/friction forces at the wheels. Held: the brakes hold the grade force;
    motoring: the limiter's torque, no friction."""
    if o[O.driver_hold] > 0.5:
        o[O.motor_torque_nm] = o[O.force_motor_wheel_n] = 0.0
        o[O.force_friction_brake_n] = -max(grade_force_n(p[P.vehicle.mass_kg], o[O.sin_grade]), 0.0)
        return
    t_dem = o[O.torque_demand_nm]
    if t_dem >= 0.0:
        o[O.force_motor_wheel_n] = wheel_force_from_motor_n(p, o[O.motor_torque_nm])
        o[O.force_friction_brake_n] = 0.0
        return
    t_min = o[O.regen_available_nm]
    if t_min > t_dem + p[P.regen.friction_assist_margin_nm]:
        t_regen, t_friction = t_min, t_dem - t_min      # friction brakes assist
    else:
        t_regen, t_friction = max(t_dem, t_min), 0.0    # regenerative braking only
    frac = min(max(o[O.regen_frac_request], 0.0), 1.0)
    t_m = frac * t_regen
    t_friction += t_regen - t_m
    o[O.motor_torque_nm] = t_m
    o[O.force_motor_wheel_n] = wheel_force_from_motor_n(p, t_m)
    o[O.force_friction_brake_n] = wheel_force_from_motor_n(p, t_friction)
