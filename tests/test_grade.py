"""Tests of ev_gym.grade: hand-computed ramps, flat road, clamping, standstill; accelerometer grade."""

import numpy as np
import pytest

from ev_gym.errors import DataError
from ev_gym.grade import distance_from_speed, grade_from_accelerometer, grade_from_elevation
from ev_gym.model.params import GRAVITY_MPS2


def _trace(n_s=600, speed_mps=10.0):
    time_s = np.arange(n_s, dtype=float)
    return time_s, np.full(n_s, speed_mps)


def test_constant_ramp_gives_atan_of_slope():
    time_s, speed_mps = _trace()
    elevation_m = 100.0 + 0.05 * distance_from_speed(time_s, speed_mps)
    res = grade_from_elevation(time_s, speed_mps, elevation_m)
    interior = slice(20, -20)
    np.testing.assert_allclose(res.grade_rad[interior], np.arctan(0.05), rtol=1e-9)
    np.testing.assert_allclose(res.grade_frac[interior], 0.05, rtol=1e-9)
    assert res.n_clamped == 0


def test_downhill_ramp_is_negative():
    time_s, speed_mps = _trace()
    elevation_m = -0.03 * distance_from_speed(time_s, speed_mps)
    res = grade_from_elevation(time_s, speed_mps, elevation_m)
    np.testing.assert_allclose(res.grade_rad[20:-20], np.arctan(-0.03), rtol=1e-9)


def test_flat_gives_zero():
    time_s, speed_mps = _trace()
    res = grade_from_elevation(time_s, speed_mps, np.full(time_s.size, 521.0))
    assert np.all(res.grade_rad == 0.0)
    assert res.n_clamped == 0


def test_clamping_is_reported():
    time_s, speed_mps = _trace()
    elevation_m = 0.30 * distance_from_speed(time_s, speed_mps)  # 30 % ramp
    res = grade_from_elevation(time_s, speed_mps, elevation_m, max_grade_frac=0.15)
    assert res.n_clamped == time_s.size
    np.testing.assert_allclose(res.grade_rad, np.arctan(0.15))
    assert res.max_grade_frac == 0.15


def test_only_steep_part_is_clamped():
    time_s, speed_mps = _trace(n_s=400)
    s_m = distance_from_speed(time_s, speed_mps)
    elevation_m = np.where(s_m < 2000.0, 0.02 * s_m, 40.0 + 0.40 * (s_m - 2000.0))
    res = grade_from_elevation(time_s, speed_mps, elevation_m)
    steep = s_m > 2100.0
    assert res.n_clamped >= steep.sum()
    assert res.n_clamped < time_s.size
    np.testing.assert_allclose(res.grade_frac[s_m < 1900.0][10:], 0.02, rtol=1e-9)


def test_standstill_does_not_blow_up():
    # drive 1 km, stop 120 s while the (coarse) elevation source keeps drifting 0.1 m/s, drive on
    speed_mps = np.concatenate([np.full(100, 10.0), np.zeros(120), np.full(100, 10.0)])
    time_s = np.arange(speed_mps.size, dtype=float)
    elevation_m = 500.0 + 0.1 * time_s
    res = grade_from_elevation(time_s, speed_mps, elevation_m, window_m=100.0)
    assert np.all(np.isfinite(res.grade_rad))
    assert np.all(np.abs(res.grade_frac) <= 0.15)
    stop = speed_mps == 0.0
    # all samples of the stop sit at one distance, hence one grade
    assert np.ptp(res.grade_rad[stop][1:-1]) == 0.0


def test_never_moving_gives_zero_grade():
    time_s = np.arange(50, dtype=float)
    res = grade_from_elevation(time_s, np.zeros(50), 500.0 + time_s)
    assert np.all(res.grade_rad == 0.0) and res.n_clamped == 0


def test_bad_input_raises():
    time_s, speed_mps = _trace(n_s=10)
    with pytest.raises(DataError, match="elevation_m"):
        grade_from_elevation(time_s, speed_mps, np.full(9, 1.0))
    with pytest.raises(DataError, match="elevation_m"):
        grade_from_elevation(time_s, speed_mps, np.r_[np.full(9, 1.0), np.nan])
    with pytest.raises(ValueError):
        grade_from_elevation(time_s, speed_mps, np.ones(10), window_m=0.0)


def _accel_trip(grade_frac=0.04, bias_mps2=0.0, n_s=600):
    """Synthetic trip on a constant grade: speed ramps 0 -> 20 m/s -> cruise -> stop; the sensor reads
    dv/dt + g sin(theta) + bias, exactly."""
    time_s = np.arange(n_s, dtype=float)
    speed_mps = np.interp(time_s, [0, 40, n_s - 60, n_s - 20, n_s - 1], [0, 20, 20, 0, 0])
    theta = np.arctan(grade_frac)
    accel = np.gradient(speed_mps, time_s) + GRAVITY_MPS2 * np.sin(theta) + bias_mps2
    rise_m = np.sin(theta) * distance_from_speed(time_s, speed_mps)[-1]
    return time_s, speed_mps, accel, theta, rise_m


def test_accelerometer_constant_grade_hand_computed():
    # 4 % grade: sin(atan(0.04)) = 0.04 / sqrt(1.0016) = 0.039968; a_meas - dv/dt = 9.80665 * 0.039968
    time_s, speed_mps, accel, theta, _ = _accel_trip(0.04)
    res = grade_from_accelerometer(time_s, speed_mps, accel)
    np.testing.assert_allclose(res.grade_rad, theta, rtol=1e-12)
    np.testing.assert_allclose(res.grade_frac, 0.04, rtol=1e-12)
    assert res.bias_mps2 == 0.0 and res.n_clamped == 0 and res.elevation_change_m is None
    # integrated elevation = sin(theta) * distance
    np.testing.assert_allclose(res.elevation_m, np.sin(theta) * res.distance_m, rtol=1e-12, atol=1e-9)


def test_accelerometer_bias_removed_from_elevation_change():
    # a 0.05 m/s^2 sensor offset would read as +0.5 % extra grade; the net rise removes it exactly
    time_s, speed_mps, accel, theta, rise_m = _accel_trip(-0.03, bias_mps2=0.05)
    no_fix = grade_from_accelerometer(time_s, speed_mps, accel)
    assert abs(np.sin(no_fix.grade_rad[100]) - np.sin(theta) - 0.05 / GRAVITY_MPS2) < 1e-12
    res = grade_from_accelerometer(time_s, speed_mps, accel, elevation_change_m=rise_m)
    np.testing.assert_allclose(res.bias_mps2, 0.05, rtol=1e-9)
    np.testing.assert_allclose(res.grade_rad, theta, rtol=1e-9)
    np.testing.assert_allclose(res.elevation_m[-1], rise_m, rtol=1e-9)


def test_accelerometer_smoothing_and_clamp():
    time_s, speed_mps, accel, _, _ = _accel_trip(0.0)
    noisy = accel + 0.2 * np.where(np.arange(time_s.size) % 2, 1.0, -1.0)  # +-0.2 m/s^2 alternating
    res = grade_from_accelerometer(time_s, speed_mps, noisy, smooth_s=5.0)
    assert np.abs(np.sin(res.grade_rad[10:-10])).max() < 0.2 / 5 / GRAVITY_MPS2 + 1e-12  # 5-point mean
    steep = grade_from_accelerometer(time_s, speed_mps, accel + 0.3 * GRAVITY_MPS2, max_grade_frac=0.15)
    assert steep.n_clamped == time_s.size
    np.testing.assert_allclose(steep.grade_frac, 0.15, rtol=1e-12)


def test_accelerometer_bad_input_raises():
    time_s, speed_mps, accel, _, _ = _accel_trip()
    with pytest.raises(DataError, match="accel_mps2"):
        grade_from_accelerometer(time_s, speed_mps, np.r_[accel[:-1], np.nan])
    with pytest.raises(DataError, match="uniform"):
        grade_from_accelerometer(np.r_[time_s[:-1], time_s[-1] + 0.5], speed_mps, accel)
    with pytest.raises(DataError, match="elevation"):
        grade_from_accelerometer(time_s, speed_mps, accel, elevation_change_m=float("nan"))
