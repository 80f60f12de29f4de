"""The rolling coefficient's cold rise (vehicle.rolling_cold_*): hand-computed values, the kernel's use of it,
the documented clamp below the floor temperature, and what the measured trips say about it."""

import dataclasses

import numpy as np
import pytest

from ev_gym import simulate
from ev_gym.config import load_config
from ev_gym.cycles import Cycle
from ev_gym.errors import ConfigError
from ev_gym.model.params import GRAVITY_MPS2, VehicleParams
from ev_gym.model.vehicle import rolling_coeff_at_ambient, rolling_coeff_of


def test_rolling_coefficient_at_ambient_by_hand():
    # f = 0.009, +4e-4 per K below 15 degC, held below 0 degC
    args = (0.009, 4e-4, 15.0, 0.0)
    assert rolling_coeff_at_ambient(*args, 25.0) == 0.009
    assert rolling_coeff_at_ambient(*args, 15.0) == 0.009
    assert rolling_coeff_at_ambient(*args, 10.0) == pytest.approx(0.009 + 5 * 4e-4)     # 0.011
    assert rolling_coeff_at_ambient(*args, 0.0) == pytest.approx(0.015)                 # 0.009 + 15 x 4e-4
    assert rolling_coeff_at_ambient(*args, -20.0) == pytest.approx(0.015)               # the clamp
    assert rolling_coeff_at_ambient(0.009, 0.0, 15.0, 0.0, -20.0) == 0.009              # no slope: f everywhere


def test_vehicle_params_refuse_a_negative_slope_or_a_floor_above_the_reference():
    with pytest.raises(ConfigError, match="rolling_cold_slope_per_k"):
        VehicleParams(rolling_cold_slope_per_k=-1e-4)
    with pytest.raises(ConfigError, match="rolling_cold_floor_temp_c"):
        VehicleParams(rolling_cold_ref_temp_c=0.0, rolling_cold_floor_temp_c=5.0)


def _cruise(config, ambient_c):
    """Steady 15 m/s on the flat: the kernel's rolling force at the last step."""
    t = np.arange(0.0, 301.0)
    res = simulate(Cycle("cruise", t, np.full(t.size, 15.0), np.zeros(t.size), "test: steady 15 m/s"),
                   config=config, ambient_temp_c=ambient_c,
                   initial_soc=0.8)
    return res.trace, res.summary


@pytest.mark.parametrize("ambient_c, f_expected", [(20.0, 0.009), (5.0, 0.013), (-15.0, 0.015)])
def test_kernel_rolling_force_uses_the_coefficient_at_the_ambient(ambient_c, f_expected):
    base = load_config("i3_stock")
    v = dataclasses.replace(base.vehicle, rolling_coeff_f=0.009, rolling_cold_slope_per_k=4e-4,
                            rolling_cold_ref_temp_c=15.0, rolling_cold_floor_temp_c=0.0)
    cfg = dataclasses.replace(base, vehicle=v)
    trace, _ = _cruise(cfg, ambient_c)
    row = trace.iloc[-1]
    speed = row["speed_mps"]
    rho = 101325.0 / (287.05 * (ambient_c + 273.15))
    normal_n = v.mass_kg * GRAVITY_MPS2 - 0.5 * rho * v.lift_coeff * v.frontal_area_m2 * speed ** 2
    assert row["force_rolling_n"] == pytest.approx(normal_n * (f_expected + v.rolling_coeff_k_s2pm2 * speed ** 2),
                                                   rel=1e-9)


def test_below_the_floor_the_clamp_is_reported_in_the_summary():
    _, cold = _cruise("i3_tum", -20.0)
    _, mild = _cruise("i3_tum", 5.0)
    v = load_config("i3_tum").vehicle
    assert cold["rolling_coeff_held"] and cold["rolling_coeff"] == rolling_coeff_of(v, v.rolling_cold_floor_temp_c)
    assert not mild["rolling_coeff_held"] and mild["rolling_coeff"] == pytest.approx(
        v.rolling_coeff_f + 10.0 * v.rolling_cold_slope_per_k)
    _, stock = _cruise("i3_stock", -20.0)         # no slope: nothing is held
    assert not stock["rolling_coeff_held"] and stock["rolling_coeff"] == 0.015
    assert not any("rolling" in n for n in cold["notes"])   # the ordinary state of a cold run, not a warning


def test_default_model_rolling_coefficient_rises_in_the_cold_as_the_loop_fitted():
    # i3_tum: f from the summer stage, the cold rise named by the winter stage (effect rolling_resistance_cold)
    import tomllib

    from ev_gym.config import CONFIG_DIR

    v = load_config().vehicle
    assert 0.007 < v.rolling_coeff_f < 0.011                      # summer fit ~0.009
    assert 0.014 < rolling_coeff_of(v, 0.0) < 0.02                 # winter: winter tyres, cold and wet roads
    assert rolling_coeff_of(v, 20.0) == v.rolling_coeff_f          # the summer trips keep the summer f
    stages = tomllib.loads((CONFIG_DIR / "i3_tum.toml").read_text())["provenance"]["stages"]
    fit = next(st["effects"]["rolling_resistance_cold"] for st in stages
               if "rolling_resistance_cold" in st.get("effects", {}))   # the winter stage with the HVAC fed
    assert fit["slope_per_k"] == pytest.approx(v.rolling_cold_slope_per_k, rel=1e-12)
    assert fit["slope_per_k"] > 5 * fit["slope_per_k_stderr"]     # named with z > 5
