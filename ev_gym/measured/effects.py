"""Library of candidate effects: each a small physical model with one or few parameters.

An effect acts on the model only through config fields (`dataclasses.replace`; cabin_heating switches on the
kernel's cabin climate, [cabin]) or an extra per-sample electrical load added to `simulate(aux_power_w=...)`
(air_conditioning only). The first parameter is the effect's magnitude.
Signs: power positive = extra load drawn from the battery.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ev_gym.model.params import ModelConfig


@dataclass(frozen=True, slots=True, kw_only=True)
class Param:
    """One effect parameter: name with unit, zero value (no effect), bounds, typical scale."""

    name: str
    null: float          # value at which the effect vanishes (or the base value is kept)
    lower: float
    upper: float
    scale: float         # typical magnitude, used to scale the optimisation
    fixed: bool = False  # held at `null` unless given (shape parameters with a physical default)
    start: float | None = None  # where the fit starts (default: `null`, or mid-range if null is outside)


@dataclass(frozen=True, slots=True, kw_only=True)
class Effect:
    """A candidate effect. `apply(config, trip, values) -> (config, extra_aux_w or None)`."""

    name: str
    params: tuple[Param, ...]
    kind: str                      # 'config' (folds into ModelConfig) or 'aux' (a load profile)
    signature: str                 # where it shows in the residual
    apply: Callable

    @property
    def magnitude(self) -> Param:
        return self.params[0]

    def null_values(self) -> dict:
        return {p.name: p.null for p in self.params}


def _rep(cfg: ModelConfig, section: str, **changes) -> ModelConfig:
    return dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), **changes)})


def cabin_start_temp_c(trip) -> float:
    """Cabin temperature at start (degC): measured cabin sensor if present, else ambient."""
    cab = trip.extras.get("cabin_temp_c")
    return float(cab[0]) if cab is not None else float(trip.ambient_temp_c[0])


def setpoint_c(trip, default_c: float = 22.0) -> float:
    """The trip's cabin set-point (degC, its metadata), else `default_c`."""
    sp = trip.meta.cabin_setpoint_c
    return float(sp) if sp is not None and np.isfinite(sp) else default_c


def _aux(cfg, trip, v):
    return _rep(cfg, "aux", power_w=cfg.aux.power_w + float(v["power_w"])), None


# HVAC effects describe an UNDECLARED load: each is zero on a trip that declares this measured channel.
DECLARED_BY = {"cabin_heating": "heater_power_w", "air_conditioning": "aircon_power_w"}

# Rated electrical power of the BMW i3's high-voltage PTC coolant heater (5.5 kW): a fixed shape parameter of
# cabin_heating (`max_power_w`, folded into `cabin.cabin_heater_power_max_w`).
HEATER_MAX_POWER_W = 5500.0


def trip_climate(cfg: ModelConfig, trip) -> ModelConfig:
    """The config a trip is replayed with: the kernel's cabin climate at the trip's own set-point, its heater
    off on a trip that declares the measured heater channel and its A/C off on one that declares the A/C
    channel (those loads are fed to the model instead); the climate off when both are declared."""
    if not cfg.cabin.enabled:
        return cfg
    heater, aircon = (getattr(trip, DECLARED_BY[n]) is not None for n in ("cabin_heating", "air_conditioning"))
    if heater and aircon:
        return _rep(cfg, "cabin", enabled=False)
    changes = {"cabin_heater_power_max_w": 0.0} if heater else {}
    if aircon:
        changes["aircon_power_max_w"] = 0.0
    return _rep(cfg, "cabin", setpoint_c=setpoint_c(trip, cfg.cabin.setpoint_c), **changes)


def aircon_w(trip, power_w, pulldown_w_per_k, tau_s) -> np.ndarray:
    """UNDECLARED A/C electrical power (W): steady `power_w` in warm weather plus a pull-down term
    pulldown*(T_cabin0 - T_set)+ * exp(-t/tau) from a hot start. Zero when the mean ambient is below
    5 degC, and on a trip that declares its measured A/C channel (that load is already fed to the model)."""
    if getattr(trip, DECLARED_BY["air_conditioning"]) is not None:
        return np.zeros(trip.n_steps)
    t = trip.time_s - trip.time_s[0]
    active = float(np.mean(trip.ambient_temp_c) >= 5.0)
    pull = pulldown_w_per_k * max(cabin_start_temp_c(trip) - setpoint_c(trip), 0.0) * np.exp(-t / tau_s)
    return active * (power_w + pull)


def _heating(cfg, trip, v):
    """The kernel's cabin climate (ev_gym/model/cabin.py) switched on with these parameters; UA 0 = off."""
    if v["ua_w_per_k"] <= 0.0:
        return _rep(cfg, "cabin", enabled=False), None
    return _rep(cfg, "cabin", enabled=True, cabin_ua_w_per_k=float(v["ua_w_per_k"]),
                cabin_heat_capacity_j_per_k=float(v["heat_capacity_j_per_k"]),
                controller_gain_w_per_k=float(v["gain_w_per_k"]),
                cabin_heater_power_max_w=float(v.get("max_power_w", HEATER_MAX_POWER_W))), None


def _aircon(cfg, trip, v):
    return cfg, aircon_w(trip, v["power_w"], v["pulldown_w_per_k"], v["tau_s"])


def _mass(cfg, trip, v):
    return _rep(cfg, "vehicle", mass_kg=cfg.vehicle.mass_kg + v["mass_kg"]), None


def _aero(cfg, trip, v):
    area = cfg.vehicle.frontal_area_m2
    return _rep(cfg, "vehicle", drag_coeff=cfg.vehicle.drag_coeff + v["delta_cda_m2"] / area), None


def _rolling(cfg, trip, v):
    # clamped at 0: the search may step below it from a low base (a negative coefficient is not a config)
    return _rep(cfg, "vehicle", rolling_coeff_f=max(cfg.vehicle.rolling_coeff_f + v["delta_f"], 0.0)), None


def _rolling_cold(cfg, trip, v):
    """f rising below a reference ambient (vehicle.rolling_cold_*): cold tyres and, in this data, the winter
    tyre set and wet roads, which are confounded with the season; held below the floor temperature."""
    return _rep(cfg, "vehicle", rolling_cold_slope_per_k=float(v["slope_per_k"]),
                rolling_cold_ref_temp_c=float(v["ref_temp_c"]),
                rolling_cold_floor_temp_c=float(v["floor_temp_c"])), None


def _regen(cfg, trip, v):
    return _rep(cfg, "limiter", charge_power_max_w=v["charge_power_max_w"],
                charge_derate_zero_temp_c=v["derate_zero_temp_c"],
                charge_derate_slope_w_per_k=v["derate_slope_w_per_k"]), None


def _regen_torque(cfg, trip, v):
    cap = min(cfg.motor.regen_torque_max_nm, v["regen_torque_max_nm"])   # a cap only lowers the envelope
    return _rep(cfg, "motor", regen_torque_max_nm=float(cap)), None


def _resistance(cfg, trip, v):
    return _rep(cfg, "battery", resistance_factor=cfg.battery.resistance_factor * v["scale"]), None


def _capacity(cfg, trip, v):
    return _rep(cfg, "battery", capacity_factor=cfg.battery.capacity_factor * v["scale"]), None


def _drivetrain(cfg, trip, v):
    eff = cfg.vehicle.diff_efficiency_frac + v["delta_eff_frac"]
    return _rep(cfg, "vehicle", diff_efficiency_frac=float(min(max(eff, 0.51), 0.999))), None


LIBRARY: tuple[Effect, ...] = (
    Effect(name="auxiliary_load", kind="config", apply=_aux,
           params=(Param(name="power_w", null=0.0, lower=0.0, upper=5000.0, scale=300.0, start=300.0),),
           signature="constant offset in battery power, at standstill too"),
    Effect(name="cabin_heating", kind="config", apply=_heating,
           params=(Param(name="ua_w_per_k", null=0.0, lower=0.0, upper=400.0, scale=50.0, start=74.0),
                   Param(name="heat_capacity_j_per_k", null=1.4e5, lower=1e4, upper=2e6, scale=1e5),
                   Param(name="gain_w_per_k", null=600.0, lower=10.0, upper=5000.0, scale=300.0),
                   Param(name="max_power_w", null=HEATER_MAX_POWER_W, lower=1000.0, upper=20000.0, scale=1000.0,
                         fixed=True)),
           signature="offset growing with (set-point - ambient), plus a warm-up at the heater's rated power "
                     "from a cold cabin (the kernel's cabin climate and stock controller)"),
    Effect(name="air_conditioning", kind="aux", apply=_aircon,
           params=(Param(name="power_w", null=0.0, lower=0.0, upper=4000.0, scale=300.0),
                   Param(name="pulldown_w_per_k", null=0.0, lower=0.0, upper=1000.0, scale=50.0),
                   Param(name="tau_s", null=300.0, lower=60.0, upper=3000.0, scale=300.0, fixed=True)),
           signature="offset in warm weather plus a decaying pull-down from a hot cabin"),
    Effect(name="extra_mass", kind="config", apply=_mass,
           params=(Param(name="mass_kg", null=0.0, lower=-300.0, upper=1000.0, scale=100.0),),
           signature="power during acceleration and uphill, more regen when braking"),
    Effect(name="aero_drag", kind="config", apply=_aero,
           params=(Param(name="delta_cda_m2", null=0.0, lower=-0.4, upper=1.5, scale=0.1),),
           signature="power growing with speed cubed"),
    Effect(name="rolling_resistance", kind="config", apply=_rolling,
           params=(Param(name="delta_f", null=0.0, lower=-0.012, upper=0.04, scale=0.002),),
           signature="power proportional to speed"),
    Effect(name="rolling_resistance_cold", kind="config", apply=_rolling_cold,
           params=(Param(name="slope_per_k", null=0.0, lower=0.0, upper=0.002, scale=1e-4, start=2e-4),
                   Param(name="ref_temp_c", null=15.0, lower=-40.0, upper=40.0, scale=5.0, fixed=True),
                   Param(name="floor_temp_c", null=0.0, lower=-40.0, upper=40.0, scale=5.0, fixed=True)),
           signature="power proportional to speed, growing with (reference - ambient) temperature: "
                     "a rolling coefficient that holds in summer and rises in the cold"),
    Effect(name="regen_limit", kind="config", apply=_regen,
           params=(Param(name="charge_power_max_w", null=1e9, lower=3e3, upper=80e3, scale=1e4),
                   Param(name="derate_zero_temp_c", null=-100.0, lower=-100.0, upper=20.0, scale=10.0,
                         fixed=True),
                   Param(name="derate_slope_w_per_k", null=1e9, lower=100.0, upper=1e9, scale=1e3,
                         fixed=True)),
           signature="less charging than predicted in strong regen events"),
    Effect(name="regen_torque_limit", kind="config", apply=_regen_torque,
           params=(Param(name="regen_torque_max_nm", null=1e9, lower=20.0, upper=250.0, scale=20.0),),
           signature="less charging than predicted in hard braking, the shortfall growing with speed "
                     "(a motor torque cap, friction brakes take the rest)"),
    Effect(name="battery_resistance", kind="config", apply=_resistance,
           params=(Param(name="scale", null=1.0, lower=0.3, upper=5.0, scale=0.2),),
           signature="voltage sag proportional to current"),
    Effect(name="battery_capacity", kind="config", apply=_capacity,
           params=(Param(name="scale", null=1.0, lower=0.5, upper=1.5, scale=0.05),),
           signature="SOC drift proportional to charge throughput"),
    Effect(name="drivetrain_efficiency", kind="config", apply=_drivetrain,
           params=(Param(name="delta_eff_frac", null=0.0, lower=-0.3, upper=0.04, scale=0.01),),
           signature="draw proportional to wheel power when motoring, less recovered when braking"),
)
BY_NAME = {e.name: e for e in LIBRARY}


def get(name: str) -> Effect:
    if name not in BY_NAME:
        from ev_gym.errors import ConfigError

        raise ConfigError(f"unknown effect {name!r}; library: {list(BY_NAME)}")
    return BY_NAME[name]
