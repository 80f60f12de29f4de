"""The floor under `ev-gym validate`'s bounds: each held-out trip with its measured heater and A/C fed.

Two parts of the model are replayed without the climate controller, so that a bound the model misses can be
told apart: missed by the controller (it draws the wrong HVAC power), or already missed without it.
* Driving physics: the whole model with the trip's measured heater and A/C channels fed as loads (the cabin
  climate off; `replay` on the trip with its channels): trip-energy error (fraction, + over-predicted) and SOC MAE
  (percentage points). No cabin model can do better than this on the energy and SOC bounds; it is what the
  driving physics, the battery and the declared loads leave.
* Cabin plant: the config's cabin lump(s) driven open loop by the measured heater and A/C electrical power
  (`cabin.run_cabin_plant`, at the trip's mean ambient as the replay runs it, from the same start), compared with
  the cabin sensor as `ev-gym validate` compares it (max(pred, sensor floor)): cabin temperature RMSE (K). Above
  the bound here, the plant itself misses the cabin given the car's real heating and cooling, and a controller
  that meets the bound does it by drawing a different HVAC power than the car.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ev_gym.measured.calibrated_model import CalibratedModel
from ev_gym.measured.effects import cabin_start_temp_c
from ev_gym.measured.fidelity import HOLDOUT, TripFidelity, cabin_rmse_as_sensed_k, energy_and_soc_errors, trip_fidelity
from ev_gym.measured.load import load_trip
from ev_gym.measured.replay import replay, step_mean
from ev_gym.model.cabin import run_cabin_plant
from ev_gym.model.params import CabinParams


@dataclass(frozen=True, slots=True, kw_only=True)
class TripFloor:
    """One trip replayed with its measured heater and A/C fed (None where the trip lacks the channels)."""

    trip: str
    fed_energy_error_frac: float          # signed, (pred - meas) / meas of the net battery energy
    fed_soc_mae_pp: float
    plant_cabin_temp_rmse_k: float | None  # the cabin plant fed the measured HVAC power, against the cabin sensor


def plant_cabin_temp_c(trip, cabin: CabinParams) -> np.ndarray:
    """End-of-step cabin temperature (degC, n_steps - 1) of the cabin plant of `cabin` (a config's [cabin]) fed the
    trip's measured heater and A/C electrical power (its controller fields are not read)."""
    n_steps = trip.n_steps - 1
    temp = run_cabin_plant(
        cabin_start_temp_c(trip, cabin.sensor_floor_start_frac), np.full(n_steps, float(np.mean(trip.ambient_temp_c))),
        *(np.zeros(n_steps) if x is None else step_mean(x) for x in (trip.heater_power_w, trip.aircon_power_w)),
        cabin.cabin_heat_capacity_j_per_k, cabin.conductance_w_per_k, cabin.solar_load_w,
        cabin.cabin_heater_efficiency_frac, cabin.aircon_cop, trip.dt_s, cabin.interior_heat_capacity_j_per_k,
        cabin.interior_conductance_w_per_k)
    return temp[1:]


def trip_floor(trip, model: CalibratedModel, *, declared_loads: bool = True) -> TripFloor:
    """The floor parts of one trip that carries its measured heater and/or A/C channel."""
    if not has_measured_hvac(trip):
        raise ValueError(f"{trip.name}: no measured heater or A/C channel to feed (the floor replays them)")
    rep = replay(trip, model, declared_loads=declared_loads)
    energy_error_frac, soc_mae_pp = energy_and_soc_errors(rep.pred, rep.meas)
    sensor = trip.extras.get("cabin_temp_c")
    plant = None
    if sensor is not None and model.config.cabin.enabled:
        plant = cabin_rmse_as_sensed_k(plant_cabin_temp_c(trip, model.config.cabin), sensor[1:])
    return TripFloor(trip=trip.name, fed_energy_error_frac=energy_error_frac, fed_soc_mae_pp=soc_mae_pp,
                     plant_cabin_temp_rmse_k=plant)


def has_measured_hvac(trip) -> bool:
    """Whether the trip carries a measured heater or A/C channel (what its floor feeds)."""
    return trip.heater_power_w is not None or trip.aircon_power_w is not None


def fidelity_and_floor_table(model: CalibratedModel, trips=HOLDOUT, *, declared_loads: bool = True
                             ) -> tuple[list[TripFidelity], list[TripFloor] | None, tuple[str, ...]]:
    """Each trip loaded once: its fidelity row (heater and A/C withheld, `fidelity.trip_fidelity`) and its floor
    (the same channels fed, `trip_floor`). Returns (rows, floors, trips without a measured heater or A/C channel);
    floors is None when any trip has none (the floor then is not defined for the set)."""
    rows, floors, missing = [], [], []
    for name in trips:
        trip = load_trip(name)
        rows.append(trip_fidelity(trip.withhold(["heater", "aircon"]), model, declared_loads=declared_loads))
        if has_measured_hvac(trip):
            floors.append(trip_floor(trip, model, declared_loads=declared_loads))
        else:
            missing.append(trip.name)
    return rows, (None if missing else floors), tuple(missing)


def format_floor_table(floors: list[TripFloor]) -> str:
    """Markdown table, one row per trip, then the medians and means the bounds read."""
    lines = ["| trip | energy error, measured HVAC fed | SOC MAE (pp), fed | cabin plant fed the measured HVAC: "
             "cabin T RMSE (K) |", "|---|---|---|---|"]
    for f in floors:
        plant = "-" if f.plant_cabin_temp_rmse_k is None else f"{f.plant_cabin_temp_rmse_k:.2f}"
        lines.append(f"| {f.trip} | {f.fed_energy_error_frac:+.3f} | {f.fed_soc_mae_pp:.2f} | {plant} |")
    med = float(np.median([abs(f.fed_energy_error_frac) for f in floors]))
    lines.append("")
    lines.append(f"with the measured HVAC fed: median |energy error| {med:.3f}; mean SOC MAE "
                 f"{np.mean([f.fed_soc_mae_pp for f in floors]):.2f} pp")
    return "\n".join(lines)
