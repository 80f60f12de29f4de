"""Replay: drive the one simulator along a measured trip and line prediction up with measurement.

The model follows the measured speed and grade at the measured (mean) ambient temperature, initial SOC
and initial battery temperature; with `declared_loads` it carries the trip's declared extra load (its notes,
'+70 kg'): `ev-gym replay` and `ev-gym validate` do, the loop only with `--declared-loads`. Declared
measured HVAC channels (heater, A/C; W electrical) are fed as `aux_power_w`; withheld ones are not. With the
config's cabin climate on ([cabin] enabled) and no HVAC channel declared, the model's own controller heats
and cools the cabin (from the trip's first cabin-sensor reading, or below it when the sensor starts at its
floor: [cabin] sensor_floor_start_frac; at the trip's set-point): the measured heater/A/C never enter.
Predictions are per step k -> k+1; the matching measured value is the mean of samples k and k+1 (power,
current, voltage) or sample k+1 (SOC, temperature).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ev_gym.measured.calibrated_model import CalibratedModel
from ev_gym.measured.effects import cabin_start_temp_c, declared_load, trip_climate
from ev_gym.model.layout import OUT
from ev_gym.simulate import simulate

CHANNELS = ("battery_power_w", "battery_current_a", "battery_voltage_v", "soc", "battery_temp_c")
CABIN_CHANNELS = ("cabin_temp_c", "cabin_heater_power_w", "power_aircon_w")


@dataclass(frozen=True, slots=True, kw_only=True)
class Replay:
    """Step-aligned arrays (length n_steps - 1): `pred[ch]`, `meas[ch]` (None if not measured)."""

    trip_name: str
    time_s: np.ndarray        # end time of each step, s from trip start
    pred: dict
    meas: dict
    aux_input_w: np.ndarray   # what was fed as aux_power_w (per sample), W
    phase: np.ndarray | None = None   # driving phase of each step (PHASES), from the measured speed

    def residual(self, channel: str) -> np.ndarray | None:
        """Measured minus predicted."""
        m = self.meas.get(channel)
        return None if m is None else m - self.pred[channel]


# Driving phases of a step k -> k+1 (the residual's phase split, residuals.parts): 0 cruise or standstill,
# 1 acceleration (dv/dt > PHASE_ACCEL_MPS2), 2 braking (dv/dt < -PHASE_ACCEL_MPS2 or measured power < 0: regen).
PHASES = ("cruise", "acceleration", "braking")
PHASE_ACCEL_MPS2 = 0.3


def step_mean(x: np.ndarray | None) -> np.ndarray | None:
    """A per-sample channel as per-step values: the mean of samples k and k+1 (None stays None)."""
    return None if x is None else 0.5 * (x[:-1] + x[1:])


def driving_phase(trip) -> np.ndarray:
    """Phase code (index into PHASES) of every step of `trip`."""
    accel = np.diff(trip.speed_mps) / trip.dt_s
    regen = step_mean(trip.battery_power_w) < 0.0
    return np.where((accel < -PHASE_ACCEL_MPS2) | regen, 2, np.where(accel > PHASE_ACCEL_MPS2, 1, 0)).astype(np.int8)


def cabin_heater_w(trip, model: CalibratedModel) -> np.ndarray:
    """Cabin heater electrical power the model's own climate controller draws on this trip (W, per
    sample; the last sample repeats the last step). Zeros where the cabin climate is off (disabled, or
    the trip declares its measured heater/A/C)."""
    heater = replay(trip, model, channels=("cabin_heater_power_w",)).pred["cabin_heater_power_w"]
    return np.concatenate((heater, heater[-1:]))


def declared_hvac_w(trip) -> np.ndarray:
    """Measured heater + A/C electrical power that the trip declares (W, per sample)."""
    total = np.zeros(trip.n_steps)
    for ch in (trip.heater_power_w, trip.aircon_power_w):
        if ch is not None:
            total += ch
    return total


def measured_steps(trip) -> dict:
    """Measured channels aligned to simulator steps."""
    return {"battery_power_w": step_mean(trip.battery_power_w), "battery_current_a": step_mean(trip.battery_current_a),
            "battery_voltage_v": step_mean(trip.battery_voltage_v), "soc": trip.soc[1:],
            "battery_temp_c": None if trip.battery_temp_c is None else trip.battery_temp_c[1:],
            "cabin_temp_c": None if "cabin_temp_c" not in trip.extras else trip.extras["cabin_temp_c"][1:]}


def replay(trip, model: CalibratedModel, *, config=None, extra_aux_w=None, cycle=None,
           meas: dict | None = None, channels: tuple[str, ...] = CHANNELS, declared_loads: bool = False) -> Replay:
    """Simulate `trip` with `model` (or `config` overriding model.config), adding `extra_aux_w` (W).
    `channels`: the simulator outputs (`ev_gym.model.layout.OUT` names) kept in `pred`. `declared_loads`:
    add the trip's declared extra load (its notes, `TripMeta.extra_mass_kg`) to the vehicle mass."""
    cfg = trip_climate(model.config if config is None else config, trip)
    if declared_loads:
        cfg = declared_load(cfg, trip)
    aux = declared_hvac_w(trip) + model.aux_profile_w(trip)
    if extra_aux_w is not None:
        aux = aux + extra_aux_w
    aux = np.maximum(aux, 0.0)
    t_batt = None if trip.battery_temp_c is None else float(trip.battery_temp_c[0])
    t_cabin = cabin_start_temp_c(trip, cfg.cabin.sensor_floor_start_frac)
    res = simulate(cycle if cycle is not None else trip.to_cycle(), cfg,
                   ambient_temp_c=float(np.mean(trip.ambient_temp_c)), initial_soc=float(trip.soc[0]),
                   initial_battery_temp_c=t_batt, initial_cabin_temp_c=t_cabin, aux_power_w=aux,
                   trace=False, out_of_range="clamp")
    mat = res.matrix
    pred = {ch: mat[:, OUT[ch]] for ch in channels}
    return Replay(trip_name=trip.name, time_s=res.time_s - trip.time_s[0], pred=pred,
                  meas=meas if meas is not None else measured_steps(trip), aux_input_w=aux,
                  phase=driving_phase(trip))

