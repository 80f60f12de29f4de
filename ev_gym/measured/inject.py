"""Test helper: add a known effect to a measured trip and write it in the same file format."""

from __future__ import annotations

import dataclasses

import numpy as np

from ev_gym.measured import effects as fx
from ev_gym.measured.calibrated_model import CalibratedModel
from ev_gym.measured.selection import Prepared, fit


def injection_base(trip, model: CalibratedModel) -> CalibratedModel:
    """The base for injection tests: `model` plus EVERY applicable library effect fitted jointly on the
    unmodified `trip` (no selection; HVAC effects whose channel the trip declares are left out).

    A selection-gated base leaves the trip's sub-threshold, library-shaped structure in the residual (on
    TripA22 a constant +260 W that only enters together with aero_drag -0.05 m^2), and the loop run on the
    injected trip then sizes injected + hidden. On this base the injected effect is the only library-shaped
    structure left; the rest is the real trip's residual (driving dynamics, noise)."""
    from ev_gym.measured.pipeline import active_candidates
    from ev_gym.measured.residuals import estimate_scales

    prep = Prepared([trip])
    names, _ = active_candidates([e.name for e in fx.LIBRARY], prep.trips)
    return fit(prep, model, names, estimate_scales(prep.replays(model))).model


def periodic_load_w(trip, amplitude_w: float, period_s: float = 120.0) -> np.ndarray:
    """A load NOT in the library: on/off square wave (W), 50 % duty."""
    t = trip.time_s - trip.time_s[0]
    return amplitude_w * ((t % period_s) < 0.5 * period_s)


def inject(trip, model: CalibratedModel, effects=(), *, extra_load_w=None):
    """Trip whose measured current, voltage and SOC carry the model's response to `effects`
    [(name, values)] (and to `extra_load_w`, W per sample): measured + (sim with - sim without)."""
    prep = Prepared([trip])
    base = prep.replays(model)[0]
    if extra_load_w is not None:
        from ev_gym.measured.replay import replay

        withr = replay(trip, model, extra_aux_w=extra_load_w)
    else:
        withr = prep.replays(model, list(effects))[0]

    def delta(ch):
        d = withr.pred[ch] - base.pred[ch]
        return np.concatenate(([d[0]], d))

    return dataclasses.replace(trip, battery_current_a=trip.battery_current_a + delta("battery_current_a"),
                               battery_voltage_v=trip.battery_voltage_v + delta("battery_voltage_v"),
                               soc=np.clip(trip.soc + delta("soc"), 0.0, 1.0),
                               source=f"{trip.source} + injected {[e for e, _ in effects] or 'periodic load'}")
