"""Energies that both `simulate`'s summary (ev_gym.summary) and the env's episode vector (ev_gym.envs.core) integrate
from the same step-record power column, declared once: (name stem, column in W). Each consumer appends its unit to
the stem, never renames it: `<stem>_j` (episode vector), `<stem>_wh` (episode metric), `<stem>_kwh` (summary).
Sign: positive = energy out of the battery / out of the grid / into the heater.
"""

from __future__ import annotations

POWER_INTEGRALS: tuple[tuple[str, str], ...] = (
    ("battery_energy", "battery_chem_power_w"),        # chemical energy taken from the cells (OCV x current)
    ("grid_energy", "power_grid_w"),                   # supplied by the charger while plugged
    ("battery_heater_energy", "battery_heater_power_w"),
    ("cabin_heater_energy", "cabin_heater_power_w"),
)
