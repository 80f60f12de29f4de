"""Unit conversions: the one place where non-SI units are turned into SI and back."""

from __future__ import annotations

ZERO_C_IN_K = 273.15
KMH_PER_MPS = 3.6
J_PER_WH = 3600.0
J_PER_KWH = 3.6e6
RPM_PER_RADPS = 60.0 / (2.0 * 3.141592653589793)


def c_to_k(temp_c):
    """Celsius -> kelvin."""
    return temp_c + ZERO_C_IN_K


def k_to_c(temp_k):
    """Kelvin -> Celsius."""
    return temp_k - ZERO_C_IN_K


def kmh_to_mps(speed_kmh):
    """km/h -> m/s."""
    return speed_kmh / KMH_PER_MPS


def mps_to_kmh(speed_mps):
    """m/s -> km/h."""
    return speed_mps * KMH_PER_MPS


def rpm_to_radps(speed_rpm):
    """rev/min -> rad/s."""
    return speed_rpm / RPM_PER_RADPS


def radps_to_rpm(omega_radps):
    """rad/s -> rev/min."""
    return omega_radps * RPM_PER_RADPS


def j_to_wh(energy_j):
    """J -> Wh."""
    return energy_j / J_PER_WH


def j_to_kwh(energy_j):
    """J -> kWh."""
    return energy_j / J_PER_KWH
