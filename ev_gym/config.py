"""Configuration files (TOML) mapped 1:1 onto the parameter dataclasses.

A file has a top-level `name` and one table per section of `ModelConfig` ([vehicle], [motor], ...).
An optional `[provenance]` table (written by `ev-gym loop --write-config`) records how the numbers were
obtained; the loader ignores it. Every key of every section must be present; an unknown or missing key is
a `ConfigError` naming the file, section and key. Exception: a section in `OPTIONAL_SECTIONS` may be left out
as a whole (it then takes its neutral defaults: no [bms] = no charge envelope), and a key in
`params.OPTIONAL_FIELDS` may be left out (its default is the neutral behaviour: [cabin] setpoint_band_k = 0 = the
stock controller). Shipped configs live in the
repository's top-level `configs/` directory, installed as package data (`ev_gym.resources`).
"""

from __future__ import annotations

import dataclasses
import tomllib
from functools import lru_cache
from pathlib import Path

from ev_gym.errors import ConfigError
from ev_gym.model.params import OPTIONAL_FIELDS, SECTION_CLASSES, ModelConfig
from ev_gym.resources import configs_dir
from ev_gym.strict_tables import check_known_keys, dataclass_from_table

CONFIG_DIR = configs_dir()
# Sections a config file may leave out: their defaults are the neutral component ([bms]: no charge envelope).
OPTIONAL_SECTIONS = frozenset({"bms"})
DEFAULT_CONFIG = "i3_tum"   # the i3 as calibrated on the TUM trips; i3_stock / study_96s2p: the study


# Config keys renamed so that each heater has one name (battery_heater_* / cabin_heater_*): old -> new. A file
# with an old key is an error naming the new one; tests/test_agents.py uses the map to check that the shipped
# agents' config differs from today's file by these renames only.
RENAMED_KEYS = {
    "thermal.heater_power_max_w": "thermal.battery_heater_power_max_w",
    "thermal.heater_efficiency_frac": "thermal.battery_heater_efficiency_frac",
    "cabin.ptc_power_max_w": "cabin.cabin_heater_power_max_w",
    "cabin.ptc_efficiency_frac": "cabin.cabin_heater_efficiency_frac",
}

def available() -> list[str]:
    """Names of the shipped model configurations (TOML files in configs/ with a [vehicle] section; the
    benchmark protocol, configs/benchmark.toml, lives beside them but is not a model)."""
    names = []
    for path in sorted(CONFIG_DIR.glob("*.toml")):
        with path.open("rb") as fh:
            if "vehicle" in tomllib.load(fh):
                names.append(path.stem)
    return names


def resolve_toml(name_or_path: str | Path, directory: Path, kind: str = "config") -> Path:
    """A TOML path: an existing file / a .toml path, or the name of a shipped `directory/<name>.toml`.
    ConfigError naming what is shipped otherwise (`kind` names the kind of file in the message)."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.exists():
            raise ConfigError(f"{kind} file not found: {path}")
        if path.is_dir():
            raise ConfigError(f"{kind} {str(path)!r} is a directory; give a TOML (or calibrated JSON) file")
        return path
    shipped = directory / f"{name_or_path}.toml"
    if not shipped.exists():
        shipped_names = sorted(p.stem for p in directory.glob("*.toml"))
        raise ConfigError(f"unknown {kind} {str(name_or_path)!r}; shipped: {shipped_names}")
    return shipped


def _resolve(name_or_path: str | Path) -> Path:
    return resolve_toml(name_or_path, CONFIG_DIR)


def config_from_dict(data: dict, *, origin: str = "<dict>") -> ModelConfig:
    """Build a `ModelConfig` from nested dicts with exactly the dataclasses' keys (and their types)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{origin}: expected a table of sections, got {type(data).__name__}")
    allowed = {"name", "provenance", *SECTION_CLASSES}
    check_known_keys(data, sorted(allowed), origin=origin, label="")
    sections = {}
    for section, cls in SECTION_CLASSES.items():
        if section not in data and section in OPTIONAL_SECTIONS:
            sections[section] = cls()
            continue
        if section not in data:
            raise ConfigError(f"{origin}: missing section [{section}]")
        sections[section] = dataclass_from_table(cls, data[section], origin=origin, label=section,
                                                 require_all=True, renamed=RENAMED_KEYS,
                                                 optional=OPTIONAL_FIELDS.get(section, ()))
    return ModelConfig(name=str(data.get("name", Path(origin).stem)), **sections)


def read_model_json(path: str | Path) -> dict:
    """A calibrated-model JSON (`ev-gym loop` report or model file) as a dict with a "model" table;
    ConfigError naming the file when it is missing, not JSON or holds no model."""
    import json

    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"model file {str(p)!r} is a directory; give a calibrated JSON file")
    if not p.is_file():
        raise ConfigError(f"model file not found: {p}")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as err:
        raise ConfigError(f"{p}: cannot parse as JSON: {err}") from None
    if not isinstance(data, dict) or not isinstance(data.get("model"), dict):
        raise ConfigError(f"{p}: no \"model\" table (expected a calibrated model from `ev-gym loop`: "
                          "{\"model\": {...}, \"aux_effects\": [...]})")
    return data


def config_to_dict(config: ModelConfig) -> dict:
    """Nested dict with the same keys as a config file (JSON/TOML friendly)."""
    out: dict = {"name": config.name}
    for section in SECTION_CLASSES:
        out[section] = dataclasses.asdict(getattr(config, section))
    return out


def load_config(name_or_path: str | Path | ModelConfig | None = None) -> ModelConfig:
    """A shipped config name (see `available()`), a TOML/JSON path, or a `ModelConfig` (returned as is)."""
    if isinstance(name_or_path, ModelConfig):
        return name_or_path
    if name_or_path is not None and not isinstance(name_or_path, str | Path):
        raise ConfigError(f"config = {name_or_path!r}: expected a config name, a TOML/JSON path or a ModelConfig")
    path = _resolve(DEFAULT_CONFIG if name_or_path is None else name_or_path)
    return _load_file(str(path.resolve()), path.stat().st_mtime_ns)


@lru_cache(maxsize=64)
def _load_file(path_str: str, mtime_ns: int) -> ModelConfig:
    """Parse a config file once per modification time (configs are immutable values)."""
    path = Path(path_str)
    try:
        if path.suffix == ".json":
            import json

            data = json.loads(path.read_text())
            data = data.get("model", data)
        else:
            data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, ValueError) as err:
        raise ConfigError(f"{path}: cannot parse: {err}") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err}") from None
    return config_from_dict(data, origin=str(path))


def to_toml(config: ModelConfig) -> str:
    """Serialise a config to TOML text (tomli-w) that `load_config` reads back unchanged."""
    import tomli_w

    return tomli_w.dumps(config_to_dict(config))
