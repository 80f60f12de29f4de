"""Vehicle body: longitudinal road-load forces (study Eqs. 1-5). Pure functions, SI units.

Sign conventions: forces resist motion when positive (aero, rolling, grade uphill, inertia when
accelerating); speeds are ground speeds >= 0; `wind_speed_mps` is a headwind when positive;
`grade_rad` is positive uphill.
"""

from __future__ import annotations

from numba import njit

from ev_gym.model.params import AIR_GAS_CONSTANT_J_PER_KGK, GRAVITY_MPS2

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
