"""The simulation kernel: one time step of the whole powertrain as a sequence of named stages.

`step` records the step's inputs in the step record `o`, runs the stages (each in the file of its component;
each reads parameters `p`, tables `tab`, the state `s` and what earlier stages wrote to `o`, and writes its
named quantities to `o`, never to `s`), then advances the state from `o`. `run_cycle` loops it over a speed
trace. `simulate`, the Gymnasium env, the vector env, calibration and benchmarks all call these functions:
there is no second copy of the physics. Names: `ev_gym.model.layout` (P, S, O); how to add a stage:
docs/architecture.md.

Step inputs are means over the step [t, t+dt]; outputs (layout.O) are step means, except `speed_mps`, `soc`,
`v_rc_v`, `battery_temp_c`, which are end-of-step values.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ev_gym.model.battery import battery_advance, battery_current, battery_source
from ev_gym.model.bms import bms_charge_envelope
from ev_gym.model.braking import braking_split
from ev_gym.model.cabin import cabin_advance, cabin_climate
from ev_gym.model.driver import driver_advance, driver_demand
from ev_gym.model.jit import NO_ALLOC
from ev_gym.model.layout import N_OUT, O
from ev_gym.model.limiter import limiter_advance, limiter_envelope, limiter_torque
from ev_gym.model.loads import electrical_loads
from ev_gym.model.motor import motor_power
from ev_gym.model.thermal import thermal_advance, thermal_balance
from ev_gym.model.vehicle import road_conditions, vehicle_advance, vehicle_motion

# The stages in order (documentation; `demand_stages` and `response_stages` call them in this order).
STAGES = ("road_conditions", "driver_demand", "cabin_climate", "electrical_loads", "battery_source",
          "limiter_envelope", "bms_charge_envelope", "limiter_torque", "braking_split", "vehicle_motion", "motor_power",
          "battery_current", "thermal_balance")
ADVANCES = ("driver_advance", "vehicle_advance", "battery_advance", "thermal_advance", "limiter_advance",
            "cabin_advance")


@njit(cache=True)
def record_inputs(o, target_now_mps: float, target_next_mps: float, grade_rad: float, ambient_temp_c: float,
                  extra_load_w: float, heater_w: float, regen_frac: float, grid_supply: float, dt_s: float,
                  cabin_heater_w: float) -> None:
    """Write the step's inputs into the step record `o` (see `step` for their meaning)."""
    o[O.target_now_mps], o[O.target_speed_mps], o[O.grade_rad] = target_now_mps, target_next_mps, grade_rad
    o[O.ambient_temp_c], o[O.extra_load_w], o[O.battery_heater_request_w] = ambient_temp_c, extra_load_w, heater_w
    o[O.regen_frac_request], o[O.grid_supply], o[O.dt_s] = regen_frac, grid_supply, dt_s
    o[O.cabin_heater_request_w] = cabin_heater_w


@njit(cache=True)
def demand_stages(p, tab, s, o) -> None:
    """What the driver asks for: road conditions, then the driver's force and torque demand."""
    road_conditions(p, tab, s, o)        # vehicle.py: air density, grade trigonometry
    driver_demand(p, tab, s, o)          # driver.py: hold, force and torque demand, PID candidates


@njit(cache=True)
def response_stages(p, tab, s, o) -> None:
    """What the powertrain delivers, from the loads to the battery temperature."""
    cabin_climate(p, tab, s, o)          # cabin.py: climate controller's heater / A/C power, cabin temperature
    electrical_loads(p, tab, s, o)       # loads.py: aux, extra and battery-heater power; battery or grid
    battery_source(p, tab, s, o)         # battery.py: OCV, R0, R1, C1 at the state; effective source
    limiter_envelope(p, tab, s, o)       # limiter.py: discharge and charge power limits
    bms_charge_envelope(p, tab, s, o)    # bms.py: charge limit within the BMS envelope (temperature x SOC)
    limiter_torque(p, tab, s, o)         # limiter.py: motor torque within the envelope, regen available
    braking_split(p, tab, s, o)          # braking.py: the study's regen rule x regen_frac, friction brakes
    vehicle_motion(p, tab, s, o)         # vehicle.py: speed over the step, resistive forces and powers
    motor_power(p, tab, s, o)            # motor.py: loss-map losses, electrical power
    battery_current(p, tab, s, o)        # battery.py: current, voltage, losses, end-of-step v_rc and SOC
    thermal_balance(p, tab, s, o)        # thermal.py: battery heat, end-of-step battery temperature


@njit(cache=True)
def advance_state(p, s, o) -> None:
    """The state after the step, from the step record."""
    driver_advance(p, s, o)
    vehicle_advance(p, s, o)
    battery_advance(p, s, o)
    thermal_advance(p, s, o)
    limiter_advance(p, s, o)
    cabin_advance(p, s, o)


@njit(**NO_ALLOC)
def step(p, tab, s, o, target_now_mps: float, target_next_mps: float, grade_rad: float,
         ambient_temp_c: float, extra_load_w: float, heater_w: float, regen_frac: float,
         grid_supply: float, dt_s: float, cabin_heater_w: float = -1.0) -> None:
    """Advance state `s` by dt_s (s) in place and write the step's quantities into `o` (layout.O).

    target_now_mps, target_next_mps: target speed at the start and end of the step (m/s).
    grade_rad: mean road grade over the step (positive uphill); ambient_temp_c: degC.
    extra_load_w: electrical load beyond the constant aux (W, e.g. cabin heater), drawn from the
    battery unless `grid_supply` > 0.5 (plugged in: aux and heater come from the grid).
    heater_w: battery heater electrical power (W), clipped to [0, battery_heater_power_max_w].
    regen_frac: fraction (0..1) of the available regenerative torque used; friction brakes the rest.
    cabin_heater_w: cabin PTC heater command (W, clipped to the PTC's rating); < 0 (default -1,
    `cabin.STOCK_CLIMATE_W`) = the stock climate controller decides.
    """
    record_inputs(o, target_now_mps, target_next_mps, grade_rad, ambient_temp_c, extra_load_w, heater_w,
                  regen_frac, grid_supply, dt_s, cabin_heater_w)
    demand_stages(p, tab, s, o)
    response_stages(p, tab, s, o)
    advance_state(p, s, o)


@njit(**NO_ALLOC)
def solve_step(p, tab, s, o, target_now_mps: float, target_next_mps: float, grade_rad: float,
               ambient_temp_c: float, extra_load_w: float, heater_w: float, regen_frac: float,
               grid_supply: float, dt_s: float, cabin_heater_w: float = -1.0) -> None:
    """`step` without advancing the state: the step's quantities in `o`, `s` untouched (a probe)."""
    record_inputs(o, target_now_mps, target_next_mps, grade_rad, ambient_temp_c, extra_load_w, heater_w,
                  regen_frac, grid_supply, dt_s, cabin_heater_w)
    demand_stages(p, tab, s, o)
    response_stages(p, tab, s, o)


@njit(**NO_ALLOC)
def probe_charge_current_a(p, tab, s, o, target_now_mps: float, target_next_mps: float, grade_rad: float,
                           ambient_temp_c: float, extra_load_w: float, heater_w: float, regen_frac: float,
                           grid_supply: float, dt_s: float, cabin_heater_w: float = -1.0) -> float:
    """Charge current (A, >= 0; 0 when discharging) of `solve_step` with these inputs; `s` untouched.

    Exact shortcut: when the driver holds or demands traction (torque demand >= 0) the motor's electrical
    power is >= 0 (losses >= 0, motor speed >= 0) and the loads are >= 0, so the battery discharges and the
    charge current is 0; only braking steps run the response stages (`o` is then complete).
    """
    record_inputs(o, target_now_mps, target_next_mps, grade_rad, ambient_temp_c, extra_load_w, heater_w,
                  regen_frac, grid_supply, dt_s, cabin_heater_w)
    demand_stages(p, tab, s, o)
    if o[O.driver_hold] > 0.5 or o[O.torque_demand_nm] >= 0.0:
        return 0.0
    response_stages(p, tab, s, o)
    return max(0.0, -o[O.battery_current_a])


@njit(cache=True)
def run_cycle(p, tab, s, target_mps, grade_rad, ambient_temp_c: float, extra_load_w, heater_w, regen_frac,
              dt_s: float, trace) -> None:
    """Run `step` over a speed trace (n samples -> n-1 steps); row k of `trace` is step k -> k+1.

    Per-step input arrays (extra_load_w, heater_w, regen_frac, grade_rad) have n-1 entries.
    """
    o = np.zeros(N_OUT)
    for k in range(target_mps.size - 1):
        step(p, tab, s, o, target_mps[k], target_mps[k + 1], grade_rad[k], ambient_temp_c, extra_load_w[k],
             heater_w[k], regen_frac[k], 0.0, dt_s)
        trace[k, :] = o
