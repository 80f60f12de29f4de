"""Electrical loads beside the motor: constant aux, extra load, the battery heater and the cabin climate
(heater + A/C, from the `cabin_climate` stage).

Kernel stage `electrical_loads`. While plugged in (`O.grid_supply` > 0.5) the grid supplies all of them and the
battery none; driving, the battery supplies them all.
"""

from __future__ import annotations

from numba import njit

from ev_gym.model.layout import O, P


@njit(cache=True)
def electrical_loads(p, tab, s, o) -> None:
    """Stage: battery heater power (request clipped to [0, battery_heater_power_max_w]), total loads, the
    battery's share, aux and grid power (W)."""
    heater = min(max(o[O.battery_heater_request_w], 0.0), p[P.thermal.battery_heater_power_max_w])
    aux_w = p[P.aux.power_w] + max(o[O.extra_load_w], 0.0)
    loads_w = aux_w + heater + o[O.power_cabin_hvac_w]
    battery_loads_w = 0.0 if o[O.grid_supply] > 0.5 else loads_w
    o[O.battery_heater_power_w], o[O.power_loads_w], o[O.battery_loads_w] = heater, loads_w, battery_loads_w
    o[O.power_aux_w] = aux_w
    o[O.power_grid_w] = loads_w - battery_loads_w
