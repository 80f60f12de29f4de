"""Strict TOML table -> frozen dataclass loading, shared by the model config (ev_gym.config), the benchmark
protocol (ev_gym.benchmark.protocol) and the agent configs (agents.config).

Every error is a `ConfigError` naming the file (`origin`), the table (`label`: "vehicle", "[train]", ...), the key
and the value. Unknown keys are errors; a key in `renamed` ("label.old" -> "label.new") names its new spelling.
Values are checked against the fields' declared types (float takes int, never bool); TOML lists become tuples for
tuple fields. Pydantic's TypeAdapter over these dataclasses was considered: it wraps the dataclasses' own
ConfigErrors into ValidationErrors and cannot name renamed keys, so the messages would have to be rebuilt here.
"""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Iterable, Mapping
from typing import Any

from ev_gym.errors import ConfigError

_WANTED = {"float": "a number", "int": "an integer", "str": "a string", "bool": "true or false"}


def check_known_keys(table: Mapping[str, Any], allowed: Iterable[str], *, origin: str, label: str,
                     renamed: Mapping[str, str] | None = None) -> None:
    """ConfigError for the first key of `table` not in `allowed`: "unknown key <label>.<key>; allowed: [...]"
    (label "" = the file's top level: "unknown top-level key '<key>'")."""
    allowed = list(allowed)
    for key in table:
        if key not in allowed:
            new = (renamed or {}).get(f"{label}.{key}")
            hint = f" (renamed: {label}.{key} is now {new})" if new else ""
            what = f"key {label}.{key}" if label else f"top-level key {key!r}"
            raise ConfigError(f"{origin}: unknown {what}{hint}; allowed: {allowed}")


def _type_name(fld: dataclasses.Field) -> str:
    kind = fld.type if isinstance(fld.type, str) else getattr(fld.type, "__name__", "")
    return kind.split("[", 1)[0]


def _checked_value(origin: str, label: str, fld: dataclasses.Field, value: Any) -> Any:
    """The value, with lists turned into tuples for tuple fields; ConfigError when its type is wrong."""
    kind = _type_name(fld)
    if isinstance(value, bool) and kind in ("float", "int"):
        ok = False
    elif kind == "float":
        ok = isinstance(value, numbers.Real)
    elif kind == "int":
        ok = isinstance(value, int)
    elif kind == "str":
        ok = isinstance(value, str)
    elif kind == "bool":
        ok = isinstance(value, bool)
    else:
        ok = True
    if not ok:
        raise ConfigError(f"{origin}: {label}.{fld.name} = {value!r}: must be {_WANTED[kind]}")
    return tuple(value) if kind == "tuple" and isinstance(value, list) else value


def dataclass_from_table(cls: type, table: Any, *, origin: str, label: str, require_all: bool = False,
                         renamed: Mapping[str, str] | None = None, optional: tuple[str, ...] = ()):
    """An instance of the dataclass `cls` from a TOML table with (a subset of, or with `require_all` all but the
    `optional` of) its fields; the dataclass's own ConfigErrors (__post_init__ checks) are prefixed with the file."""
    if not isinstance(table, dict):
        raise ConfigError(f"{origin}: [{label.strip('[]')}] must be a table, got {table!r}")
    fields = dataclasses.fields(cls)
    check_known_keys(table, [f.name for f in fields], origin=origin, label=label, renamed=renamed)
    if require_all:
        for fld in fields:
            if fld.name not in table and fld.name not in optional:
                raise ConfigError(f"{origin}: missing key {label}.{fld.name}")
    values = {f.name: _checked_value(origin, label, f, table[f.name]) for f in fields if f.name in table}
    try:
        return cls(**values)
    except ConfigError as err:
        raise ConfigError(f"{origin}: {err}") from None
    except TypeError as err:
        raise ConfigError(f"{origin}: [{label.strip('[]')}] {err}") from None
