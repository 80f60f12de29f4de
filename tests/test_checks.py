"""Attribution checks against measured channels, and the regen torque cap effect, on hand-made values."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ev_gym.measured import effects as fx
from ev_gym.measured.calibrated_model import load_model
from ev_gym.measured.checks import regen_torque_check
from ev_gym.measured.load import load_trip


def test_regen_torque_limit_only_lowers_the_envelope():
    base = load_model("i3_stock").config   # the study's 250 Nm envelope (i3_tum has the fitted 83 Nm)
    assert base.motor.regen_torque_max_nm == 250.0
    cfg = fx.get("regen_torque_limit").configure(base, {"regen_torque_max_nm": 80.0})
    assert cfg.motor.regen_torque_max_nm == 80.0
    again = fx.get("regen_torque_limit").configure(cfg, {"regen_torque_max_nm": 120.0})
    assert again.motor.regen_torque_max_nm == 80.0


def test_regen_torque_check_hand_computed():
    trip = load_trip("TripA22")
    torque = np.linspace(-100.0, 100.0, 1001)
    trip = dataclasses.replace(trip, extras={**trip.extras, "motor_torque_nm": torque})
    model = load_model()
    model = model.with_effect("regen_torque_limit", {"regen_torque_max_nm": 80.0})
    check = regen_torque_check(model, [trip])
    assert check["model_cap_nm"] == 80.0
    assert check["measured_floor_nm"] == pytest.approx(99.8)          # 0.1th percentile of -100..100
    assert check["measured_min_nm"] == pytest.approx(100.0)
    # braking samples (< -5 Nm): -100 .. -5.2 in 0.2 steps = 475; beyond the cap (< -80): -100 .. -80.2 = 100
    assert check["braking_share_beyond_cap"] == pytest.approx(100 / 475)


def test_regen_torque_check_without_channel_is_none():
    trip = load_trip("TripA22")
    extras = {k: v for k, v in trip.extras.items() if k != "motor_torque_nm"}
    assert regen_torque_check(load_model(), [dataclasses.replace(trip, extras=extras)]) is None
