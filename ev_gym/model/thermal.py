"""Battery temperature: isothermal (the study: pack at ambient) or one lumped heat capacity.

Lumped: C dT/dt = Q_gen + eta_h P_heater - UA (T - T_ambient), solved exactly over the step (exponential
exchange with ambient at constant heat). Kernel stages `thermal_balance` and `thermal_advance`.
"""

from __future__ import annotations

import math

from numba import njit

from ev_gym.model.layout import O, P, S


@njit(cache=True)
def thermal_balance(p, tab, s, o) -> None:
    """Stage: battery heat (W, Joule + RC losses; + eta_h x heater into the pack) and end-of-step temperature."""
    th, i = P.thermal, o[O.battery_current_a]
    heater_heat_w = p[th.battery_heater_efficiency_frac] * o[O.battery_heater_power_w]
    heat_w = o[O.r0_ohm] * i * i + o[O.v_rc_mean_v] * i + heater_heat_w
    o[O.battery_heat_w] = heat_w - heater_heat_w
    amb, dt_s = o[O.ambient_temp_c], o[O.dt_s]
    if p[th.is_lumped] > 0.5:
        k = math.exp(-p[th.ua_ambient_w_per_k] * dt_s / p[th.heat_capacity_j_per_k])
        o[O.battery_temp_c] = amb + (s[S.battery_temp_c] - amb) * k + heat_w / p[th.ua_ambient_w_per_k] * (1.0 - k)
    else:
        o[O.battery_temp_c] = amb


@njit(cache=True)
def thermal_advance(p, s, o) -> None:
    """State: end-of-step battery temperature."""
    s[S.battery_temp_c] = o[O.battery_temp_c]
