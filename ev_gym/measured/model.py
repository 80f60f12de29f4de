"""`CalibratedModel`: a ModelConfig plus the load-profile effects (A/C) that have no config field.
JSON: {"model": <config dict, loadable by ev_gym.config.load_config>, "aux_effects": [...]}."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ev_gym.config import config_from_dict, config_to_dict, load_config
from ev_gym.measured import effects as fx
from ev_gym.model.params import ModelConfig


@dataclass(frozen=True, slots=True, kw_only=True)
class CalibratedModel:
    """Config + aux effects, each (effect name, ((param, value), ...))."""

    config: ModelConfig
    aux_effects: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = ()

    def with_effect(self, name: str, values: dict) -> CalibratedModel:
        """Fold a config effect into the config, or append an aux effect."""
        eff = fx.get(name)
        if eff.kind == "config":
            cfg, _ = eff.apply(self.config, None, values)
            return CalibratedModel(config=cfg, aux_effects=self.aux_effects)
        return CalibratedModel(config=self.config,
                               aux_effects=(*self.aux_effects, (name, tuple(values.items()))))

    def aux_profile_w(self, trip, names=None) -> np.ndarray:
        """Sum of the aux effects' loads on this trip (W, per sample); only effects in `names` if given."""
        total = np.zeros(trip.n_steps)
        for name, values in self.aux_effects:
            if names is None or name in names:
                _, load = fx.get(name).apply(self.config, trip, dict(values))
                total += load
        return total

    def cabin_heater_w(self, trip) -> np.ndarray:
        """Cabin heater electrical power the model's own climate controller draws on this trip (W, per
        sample; the last sample repeats the last step). Zeros where the cabin climate is off (disabled, or
        the trip declares its measured heater/A/C)."""
        from ev_gym.measured.replay import replay

        heater = replay(trip, self, channels=("cabin_heater_power_w",)).pred["cabin_heater_power_w"]
        return np.concatenate((heater, heater[-1:]))

    def to_dict(self) -> dict:
        return {"model": config_to_dict(self.config),
                "aux_effects": [{"name": n, "parameters": dict(v)} for n, v in self.aux_effects]}

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=1))
        return path


def load_model(path_or_name=None) -> CalibratedModel:
    """A calibrated JSON (report or model file), a config TOML/name, or None (default config)."""
    if path_or_name is not None and str(path_or_name).endswith(".json"):
        from ev_gym.config import read_model_json

        data = read_model_json(path_or_name)
        cfg = config_from_dict(data["model"], origin=str(path_or_name))
        aux = tuple((e["name"], tuple(e["parameters"].items())) for e in data.get("aux_effects", []))
        return CalibratedModel(config=cfg, aux_effects=aux)
    return CalibratedModel(config=load_config(path_or_name))
