"""Library of candidate effects: each a small physical model with one or few parameters.

Effects are data: each parameter names the config field it writes and how (`Param.field`, `Param.op`: add,
multiply, set, or a cap that only lowers), and one `Effect.configure` applies any of them
(`dataclasses.replace`; cabin_heating also switches on the kernel's cabin climate, [cabin]). A load-profile
effect (air_conditioning only) instead adds a per-sample electrical load to `simulate(aux_power_w=...)`
(`Effect.profile`). The first parameter is the effect's magnitude.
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
    """One effect parameter: name with unit, zero value (no effect), bounds, typical scale, and the config
    field it acts on (`field` "section.name", `op` how: see `OPS`; None for a load-profile parameter)."""

    name: str
    null: float          # value at which the effect vanishes (or the base value is kept)
    lower: float
    upper: float
    scale: float         # typical magnitude, used to scale the optimisation
    fixed: bool = False  # held at `null` unless given (shape parameters with a physical default)
    start: float | None = None  # where the fit starts (default: `null`, or mid-range if null is outside)
    field: str | None = None    # "section.field" of ModelConfig this parameter writes
    op: str = "set"             # "add" | "mul" | "set" | "min" (see OPS)
    per: str | None = None      # "section.field" the value is divided by before `op` (aero: per frontal area)
    clip: tuple[float, float] | None = None  # the written field is clipped to this range (documented clamp)


# How a parameter value v changes its config field x: x + v, x * v, v, or min(x, v) (a cap only lowers).
OPS = {"add": lambda x, v: x + v, "mul": lambda x, v: x * v, "set": lambda x, v: v, "min": min}


@dataclass(frozen=True, slots=True, kw_only=True)
class Effect:
    """A candidate effect, declared as data: its parameters (each with the config field it writes and how)
    or, for a load profile (kind 'aux'), `profile(trip, **values) -> W per sample`. `switch`: a boolean
    config field set true when the magnitude is above its null, false (and nothing else written) otherwise."""

    name: str
    params: tuple[Param, ...]
    kind: str                      # 'config' (folds into ModelConfig) or 'aux' (a load profile)
    signature: str                 # where it shows in the residual
    profile: Callable | None = None
    switch: str | None = None
    # physical prior range of the magnitude (its units): with Criteria.priors, a fit outside it is not named
    prior: tuple[float, float] | None = None

    @property
    def magnitude(self) -> Param:
        return self.params[0]

    def null_values(self) -> dict:
        return {p.name: p.null for p in self.params}

    def configure(self, cfg: ModelConfig, values: dict) -> ModelConfig:
        """`cfg` with this effect's parameter `values` written into their config fields (unchanged for a
        load profile)."""
        if self.switch is not None:
            on = float(values[self.magnitude.name]) > self.magnitude.null
            cfg = _set(cfg, self.switch, on)
            if not on:
                return cfg
        for p in self.params:
            if p.field is None:
                continue
            v = float(values.get(p.name, p.null))
            if p.per is not None:
                v /= _get(cfg, p.per)
            x = OPS[p.op](_get(cfg, p.field), v)
            if p.clip is not None:
                x = min(max(x, p.clip[0]), p.clip[1])
            cfg = _set(cfg, p.field, float(x))
        return cfg

    def load_w(self, trip, values: dict) -> np.ndarray:
        """The extra electrical load (W, per sample) of a load-profile effect on `trip`."""
        return self.profile(trip, **{p.name: float(values.get(p.name, p.null)) for p in self.params})


def _get(cfg: ModelConfig, key: str):
    section, name = key.split(".")
    return getattr(getattr(cfg, section), name)


def _set(cfg: ModelConfig, key: str, value) -> ModelConfig:
    section, name = key.split(".")
    return _rep(cfg, section, **{name: value})


def _rep(cfg: ModelConfig, section: str, **changes) -> ModelConfig:
    return dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), **changes)})


# The TUM cabin sensor reads 10.0 degC at and below its floor (the raw files' head-level thermocouples show
# 6-9 degC at those starts).
CABIN_SENSOR_FLOOR_C = 10.0


def cabin_start_temp_c(trip, sensor_floor_start_frac: float = 0.0) -> float:
    """Cabin temperature at start (degC): measured cabin sensor if present, else ambient. A sensor start at its
    floor (CABIN_SENSOR_FLOOR_C) is only an upper bound: the cabin then starts `sensor_floor_start_frac` of the
    way from the floor down to the ambient ([cabin] sensor_floor_start_frac; 0: at the floor)."""
    cab = trip.extras.get("cabin_temp_c")
    if cab is None:
        return float(trip.ambient_temp_c[0])
    start, ambient = float(cab[0]), float(trip.ambient_temp_c[0])
    if sensor_floor_start_frac > 0.0 and start <= CABIN_SENSOR_FLOOR_C and ambient < start:
        return start - sensor_floor_start_frac * (start - ambient)
    return start


def setpoint_c(trip, default_c: float = 22.0) -> float:
    """The trip's cabin set-point (degC, its metadata), else `default_c`."""
    sp = trip.meta.cabin_setpoint_c
    return float(sp) if sp is not None and np.isfinite(sp) else default_c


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


def declared_load(cfg: ModelConfig, trip) -> ModelConfig:
    """The config with the trip's declared extra load (`trip.meta.extra_mass_kg`, kg, from notes such as
    '+70 kg') added to the vehicle mass, as the extra_mass effect adds it; unchanged without one."""
    kg = float(trip.meta.extra_mass_kg)
    return get("extra_mass").configure(cfg, {"mass_kg": kg}) if kg else cfg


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


INF = float("inf")
# Prior ranges (Effect.prior), stated: auxiliary load up to 2 kW (the i3's standing draw is 1-5 A at ~360 V);
# cabin UA up to 200 W/K; A/C up to 3 kW; extra mass -150..+600 kg (four adults and luggage, or a base that
# already carries too much); drag area +-0.2 m^2 (+-30 % of the i3's 0.69 m^2); rolling coefficient -0.006..
# +0.008 about the base; its cold rise up to 1e-3 per K; a regen torque cap 40-250 Nm; pack resistance x0.5-2;
# capacity x0.85-1.1; drivetrain efficiency +-10 points. regen_limit (a power cap) has none.
LIBRARY: tuple[Effect, ...] = (
    Effect(name="auxiliary_load", prior=(0.0, 2000.0), kind="config",
           params=(Param(name="power_w", null=0.0, lower=0.0, upper=5000.0, scale=300.0, start=300.0,
                         field="aux.power_w", op="add"),),
           signature="constant offset in battery power, at standstill too"),
    # the kernel's cabin climate; UA 0 = off
    Effect(name="cabin_heating", prior=(0.0, 200.0), kind="config", switch="cabin.enabled",
           params=(Param(name="ua_w_per_k", null=0.0, lower=0.0, upper=400.0, scale=50.0, start=74.0,
                         field="cabin.cabin_ua_w_per_k"),
                   Param(name="heat_capacity_j_per_k", null=1.4e5, lower=1e4, upper=2e6, scale=1e5,
                         field="cabin.cabin_heat_capacity_j_per_k"),
                   Param(name="gain_w_per_k", null=600.0, lower=10.0, upper=5000.0, scale=300.0,
                         field="cabin.controller_gain_w_per_k"),
                   Param(name="max_power_w", null=HEATER_MAX_POWER_W, lower=1000.0, upper=20000.0, scale=1000.0,
                         fixed=True, field="cabin.cabin_heater_power_max_w")),
           signature="offset growing with (set-point - ambient), plus a warm-up at the heater's rated power "
                     "from a cold cabin (the kernel's cabin climate and stock controller)"),
    Effect(name="air_conditioning", prior=(0.0, 3000.0), kind="aux", profile=aircon_w,
           params=(Param(name="power_w", null=0.0, lower=0.0, upper=4000.0, scale=300.0),
                   Param(name="pulldown_w_per_k", null=0.0, lower=0.0, upper=1000.0, scale=50.0),
                   Param(name="tau_s", null=300.0, lower=60.0, upper=3000.0, scale=300.0, fixed=True)),
           signature="offset in warm weather plus a decaying pull-down from a hot cabin"),
    Effect(name="extra_mass", prior=(-150.0, 600.0), kind="config",
           params=(Param(name="mass_kg", null=0.0, lower=-300.0, upper=1000.0, scale=100.0,
                         field="vehicle.mass_kg", op="add"),),
           signature="power during acceleration and uphill, more regen when braking"),
    Effect(name="aero_drag", prior=(-0.2, 0.2), kind="config",
           params=(Param(name="delta_cda_m2", null=0.0, lower=-0.4, upper=1.5, scale=0.1,
                         field="vehicle.drag_coeff", op="add", per="vehicle.frontal_area_m2"),),
           signature="power growing with speed cubed"),
    # clipped at 0: the search may step below it from a low base (a negative coefficient is not a config)
    Effect(name="rolling_resistance", prior=(-0.006, 0.008), kind="config",
           params=(Param(name="delta_f", null=0.0, lower=-0.012, upper=0.04, scale=0.002,
                         field="vehicle.rolling_coeff_f", op="add", clip=(0.0, INF)),),
           signature="power proportional to speed"),
    # f rising below a reference ambient: cold tyres and, in this data, the winter tyre set and wet roads,
    # which are confounded with the season; held below the floor temperature
    Effect(name="rolling_resistance_cold", prior=(0.0, 0.001), kind="config",
           params=(Param(name="slope_per_k", null=0.0, lower=0.0, upper=0.002, scale=1e-4, start=2e-4,
                         field="vehicle.rolling_cold_slope_per_k"),
                   Param(name="ref_temp_c", null=15.0, lower=-40.0, upper=40.0, scale=5.0, fixed=True,
                         field="vehicle.rolling_cold_ref_temp_c"),
                   Param(name="floor_temp_c", null=0.0, lower=-40.0, upper=40.0, scale=5.0, fixed=True,
                         field="vehicle.rolling_cold_floor_temp_c")),
           signature="power proportional to speed, growing with (reference - ambient) temperature: "
                     "a rolling coefficient that holds in summer and rises in the cold"),
    Effect(name="regen_limit", kind="config",
           params=(Param(name="charge_power_max_w", null=1e9, lower=3e3, upper=80e3, scale=1e4,
                         field="limiter.charge_power_max_w"),
                   Param(name="derate_zero_temp_c", null=-100.0, lower=-100.0, upper=20.0, scale=10.0,
                         fixed=True, field="limiter.charge_derate_zero_temp_c"),
                   Param(name="derate_slope_w_per_k", null=1e9, lower=100.0, upper=1e9, scale=1e3,
                         fixed=True, field="limiter.charge_derate_slope_w_per_k")),
           signature="less charging than predicted in strong regen events"),
    Effect(name="regen_torque_limit", prior=(40.0, 250.0), kind="config",     # a cap only lowers the envelope
           params=(Param(name="regen_torque_max_nm", null=1e9, lower=20.0, upper=250.0, scale=20.0,
                         field="motor.regen_torque_max_nm", op="min"),),
           signature="less charging than predicted in hard braking, the shortfall growing with speed "
                     "(a motor torque cap, friction brakes take the rest)"),
    Effect(name="battery_resistance", prior=(0.5, 2.0), kind="config",
           params=(Param(name="scale", null=1.0, lower=0.3, upper=5.0, scale=0.2,
                         field="battery.resistance_factor", op="mul"),),
           signature="voltage sag proportional to current"),
    Effect(name="battery_capacity", prior=(0.85, 1.1), kind="config",
           params=(Param(name="scale", null=1.0, lower=0.5, upper=1.5, scale=0.05,
                         field="battery.capacity_factor", op="mul"),),
           signature="SOC drift proportional to charge throughput"),
    Effect(name="drivetrain_efficiency", prior=(-0.1, 0.1), kind="config",
           params=(Param(name="delta_eff_frac", null=0.0, lower=-0.3, upper=0.04, scale=0.01,
                         field="vehicle.diff_efficiency_frac", op="add", clip=(0.51, 0.999)),),
           signature="draw proportional to wheel power when motoring, less recovered when braking"),
)
BY_NAME = {e.name: e for e in LIBRARY}


def get(name: str) -> Effect:
    if name not in BY_NAME:
        from ev_gym.errors import ConfigError

        raise ConfigError(f"unknown effect {name!r}; library: {list(BY_NAME)}")
    return BY_NAME[name]
