"""Argument checks shared by the measured-data commands (replay, loop, mass-check)."""

from __future__ import annotations

from ev_gym.errors import ConfigError


def withhold_channels(text: str) -> list[str]:
    """`--withhold heater,aircon` -> ['heater', 'aircon']; ConfigError naming an unknown channel, before
    any trip is loaded."""
    from ev_gym.measured.trip import WITHHOLDABLE

    names = [w.strip() for w in text.split(",") if w.strip()]
    unknown = [w for w in names if w not in WITHHOLDABLE]
    if unknown:
        raise ConfigError(f"--withhold: unknown channel(s) {unknown}; choose from {sorted(WITHHOLDABLE)}")
    return names
