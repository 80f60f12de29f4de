"""Vehicle body: longitudinal road-load forces (study Eqs. 1-5) and the kernel's vehicle stages. SI units.

Stages (`ev_gym.model.kernel.step`): `road_conditions` (air density, grade trigonometry, the rolling
coefficient at the step's ambient temperature), `vehicle_motion`
(speed over the step, resistive forces and powers), `vehicle_advance` (speed and odometer state).

Sign conventions: forces resist motion when positive (aero, rolling, grade uphill, inertia when
accelerating); speeds are ground speeds >= 0; `wind_speed_mps` is a headwind when positive;
`grade_rad` is positive uphill.
"""

from __future__ import annotations

import math

from numba import njit

from ev_gym.model.layout import O, P, S
from ev_gym.model.params import AIR_GAS_CONSTANT_J_PER_KGK, GRAVITY_MPS2, VehicleParams
from ev_gym.model.units import ZERO_C_IN_K

STANDARD_PRESSURE_PA = 101325.0


@njit(cache=True)
def air_density_kgpm3(ambient_temp_k: float, pressure_pa: float) -> float:
    """Dry-air density from the ideal gas law (kg/m^3): rho = p / (R_air T)."""
    return pressure_pa / (AIR_GAS_CONSTANT_J_PER_KGK * ambient_temp_k)


@njit(cache=True)
def aero_force_n(rho_kgpm3: float, drag_coeff: float, frontal_area_m2: float, speed_mps: float,
                 wind_speed_mps: float) -> float:
    """Aerodynamic drag 1/2 rho Cd A v_air |v_air| (N), v_air = speed + headwind."""
    v_air = speed_mps + wind_speed_mps
    return 0.5 * rho_kgpm3 * drag_coeff * frontal_area_m2 * v_air * abs(v_air)


@njit(cache=True)
def rolling_force_n(mass_kg: float, cos_grade: float, rho_kgpm3: float, lift_coeff: float,
                    frontal_area_m2: float, speed_mps: float, wind_speed_mps: float, f: float,
                    k_s2pm2: float) -> float:
    """Rolling resistance (m g cos a - 1/2 rho C_L A v_air^2)(f + K v^2) (N), zero at standstill.

    Takes cos(a) rather than a so that a time step evaluates the trigonometry once."""
    if speed_mps <= 0.0:
        return 0.0
    v_air = speed_mps + wind_speed_mps
    lift_n = 0.5 * rho_kgpm3 * lift_coeff * frontal_area_m2 * v_air * v_air
    normal_n = mass_kg * GRAVITY_MPS2 * cos_grade - lift_n
    return max(normal_n, 0.0) * (f + k_s2pm2 * speed_mps * speed_mps)


@njit(cache=True)
def rolling_coeff_at_ambient(f: float, cold_slope_per_k: float, ref_temp_c: float, floor_temp_c: float,
                             ambient_temp_c: float) -> float:
    """Rolling coefficient f (-) at an ambient temperature (degC): f at and above `ref_temp_c`, rising by
    `cold_slope_per_k` per K below it, held at its `floor_temp_c` value below `floor_temp_c`."""
    below_k = min(max(ref_temp_c - ambient_temp_c, 0.0), ref_temp_c - floor_temp_c)
    return f + cold_slope_per_k * below_k


def rolling_coeff_of(vehicle: VehicleParams, ambient_temp_c: float) -> float:
    """Rolling coefficient f (-) of a config's vehicle at an ambient temperature (degC), as the kernel uses it."""
    return rolling_coeff_at_ambient(vehicle.rolling_coeff_f, vehicle.rolling_cold_slope_per_k,
                                    vehicle.rolling_cold_ref_temp_c, vehicle.rolling_cold_floor_temp_c, ambient_temp_c)


@njit(cache=True)
def grade_force_n(mass_kg: float, sin_grade: float) -> float:
    """Grade force m g sin a (N), positive uphill (takes sin a)."""
    return mass_kg * GRAVITY_MPS2 * sin_grade


@njit(cache=True)
def road_load_n(mass_kg: float, cos_grade: float, sin_grade: float, rho_kgpm3: float, drag_coeff: float,
                lift_coeff: float, frontal_area_m2: float, speed_mps: float, wind_speed_mps: float, f: float,
                k_s2pm2: float) -> float:
    """Aero + rolling + grade force at one speed (N), without inertia."""
    return (aero_force_n(rho_kgpm3, drag_coeff, frontal_area_m2, speed_mps, wind_speed_mps)
            + rolling_force_n(mass_kg, cos_grade, rho_kgpm3, lift_coeff, frontal_area_m2, speed_mps,
                              wind_speed_mps, f, k_s2pm2)
            + grade_force_n(mass_kg, sin_grade))


@njit(cache=True)
def road_load_at_n(p, o, speed_mps: float) -> float:
    """Aero + rolling + grade force (N) of this vehicle at `speed_mps` under the step's road conditions."""
    v = P.vehicle
    return road_load_n(p[v.mass_kg], o[O.cos_grade], o[O.sin_grade], o[O.air_density_kgpm3], p[v.drag_coeff],
                       p[v.lift_coeff], p[v.frontal_area_m2], speed_mps, p[P.site.wind_speed_mps],
                       o[O.rolling_coeff], p[v.rolling_coeff_k_s2pm2])


@njit(cache=True)
def road_conditions(p, tab, s, o) -> None:
    """Stage: air density at the ambient temperature and pressure, cos and sin of the step's grade, the
    rolling coefficient at the ambient temperature."""
    v = P.vehicle
    o[O.air_density_kgpm3] = air_density_kgpm3(o[O.ambient_temp_c] + ZERO_C_IN_K, p[P.site.pressure_pa])
    o[O.cos_grade], o[O.sin_grade] = math.cos(o[O.grade_rad]), math.sin(o[O.grade_rad])
    o[O.rolling_coeff] = rolling_coeff_at_ambient(p[v.rolling_coeff_f], p[v.rolling_cold_slope_per_k],
                                                  p[v.rolling_cold_ref_temp_c], p[v.rolling_cold_floor_temp_c],
                                                  o[O.ambient_temp_c])


@njit(cache=True)
def vehicle_motion(p, tab, s, o) -> None:
    """Stage: e m dv/dt = F_motor + F_brake - F_road(v_mean), fixed point on the mean speed, then the
    resistive forces and powers at the mean speed. Held at standstill: speed 0, brakes hold (no work)."""
    v = P.vehicle
    mass, e_m, dt_s = p[v.mass_kg], p[v.inertia_factor] * p[v.mass_kg], o[O.dt_s]
    hold = o[O.driver_hold] > 0.5
    v0, f_motor, f_brake = s[S.speed_mps], o[O.force_motor_wheel_n], o[O.force_friction_brake_n]
    v1 = 0.0
    if not hold:
        v1 = o[O.target_speed_mps]
        for _ in range(3):
            f_road = road_load_at_n(p, o, 0.5 * (v0 + v1))
            v1 = v0 + (f_motor + f_brake - f_road) * dt_s / e_m
        if v1 < 0.0:  # stopped within the step: brakes take what is not needed
            v1 = 0.0
            f_road = road_load_at_n(p, o, 0.5 * v0)
            f_brake = min(0.0, f_road - e_m * v0 / dt_s - f_motor)
    v_mean = 0.5 * (v0 + v1)
    rho, wind = o[O.air_density_kgpm3], p[P.site.wind_speed_mps]
    f_aero = aero_force_n(rho, p[v.drag_coeff], p[v.frontal_area_m2], v_mean, wind)
    f_roll = rolling_force_n(mass, o[O.cos_grade], rho, p[v.lift_coeff], p[v.frontal_area_m2], v_mean, wind,
                             o[O.rolling_coeff], p[v.rolling_coeff_k_s2pm2])
    f_grade = grade_force_n(mass, o[O.sin_grade])
    f_inertia = e_m * (v1 - v0) / dt_s
    f_grade_power = 0.0 if hold else f_grade
    o[O.speed_mps], o[O.mean_speed_mps] = v1, v_mean
    o[O.accel_mps2] = (v1 - v0) / dt_s
    o[O.speed_error_mps] = o[O.target_speed_mps] - v1
    o[O.force_friction_brake_n] = f_brake
    o[O.force_aero_n], o[O.force_rolling_n], o[O.force_grade_n], o[O.force_inertia_n] = \
        f_aero, f_roll, f_grade, f_inertia
    o[O.power_aero_w] = f_aero * v_mean
    o[O.power_rolling_w] = f_roll * v_mean
    o[O.power_grade_w] = f_grade_power * v_mean
    o[O.power_inertia_w] = f_inertia * v_mean
    o[O.power_wheel_w] = f_motor * v_mean
    o[O.power_friction_brake_w] = -f_brake * v_mean


@njit(cache=True)
def vehicle_advance(p, s, o) -> None:
    """State: end-of-step speed and the odometer."""
    s[S.speed_mps] = o[O.speed_mps]
    s[S.distance_m] += o[O.mean_speed_mps] * o[O.dt_s]
