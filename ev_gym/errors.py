"""Exceptions with enough context to fix the input: file, column/field and offending value."""

from __future__ import annotations


class EvGymError(Exception):
    """Base class of every ev_gym error."""


class ConfigError(EvGymError, ValueError):
    """A configuration file or argument is wrong (unknown/missing key, bad value)."""


class UnknownArgumentError(ConfigError, TypeError):
    """An unknown keyword argument. Also a TypeError with Python's own wording ("got an unexpected keyword
    argument 'x'"), so clients that probe optional arguments the usual way (TorchRL's GymEnv drops
    `frameskip` on that TypeError) keep working."""


class DataError(EvGymError, ValueError):
    """An input data file is malformed. The message names file, column and value."""

    def __init__(self, message: str, *, file: str | None = None, column: str | None = None,
                 value: object = None):
        self.file, self.column, self.value = file, column, value
        where = []
        if file is not None:
            where.append(f"file {file!s}")
        if column is not None:
            where.append(f"column {column!r}")
        if value is not None:
            where.append(f"value {value!r}")
        super().__init__(f"{message} ({', '.join(where)})" if where else message)


class TableRangeError(EvGymError, ValueError):
    """A lookup left the range of a table while the out-of-range policy is 'raise'."""


class UnsupportedRenderModeError(ConfigError, TypeError):
    """A render mode the env does not have. Also a TypeError, so callers that probe for rendering
    support the usual way (SB3's make_vec_env retries without render_mode on TypeError) keep working."""


class OutputError(EvGymError, ValueError):
    """An output path that cannot be written (names the option and the path)."""
