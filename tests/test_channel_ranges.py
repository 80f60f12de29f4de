"""Physically impossible channel values are an error naming the channel, never a silent replay."""

import numpy as np
import pytest

from ev_gym.config import load_config
from ev_gym.errors import DataError
from ev_gym.measured.channel_ranges import MARGIN, ChannelRanges, default_ranges
from ev_gym.measured.load import load_trip
from ev_gym.measured.trip import trip_from_frame

WINTER_TRIP = "TripB18"  # heater on most of the way (peaks at 6.7 kW)


def _reloaded(edit):
    """The shipped winter trip through the loader again, its canonical frame edited by `edit(frame)`."""
    trip = load_trip(WINTER_TRIP)
    frame = trip.to_frame()
    edit(frame)
    return trip_from_frame(frame, name=trip.name, source="edited copy", meta=trip.meta)


def test_bounds_are_the_cars_ratings_times_the_margin():
    r = ChannelRanges.from_config(load_config("i3_tum"))
    assert r.heater_power_max_w == pytest.approx(1.5 * 5500.0) and MARGIN == 1.5
    assert r.current_discharge_max_a == pytest.approx(1.5 * 410.0)
    assert r.current_charge_max_a == pytest.approx(1.5 * 180.0)
    assert r.voltage_range_v == pytest.approx((0.85 * 96 * 3.0, 1.05 * 96 * 4.15))
    assert r.soc_rate_max_per_s == pytest.approx(1.5 * 410.0 / (60.0 * 3600.0), rel=0.05)  # ~60 Ah pack
    study = ChannelRanges.from_config(load_config("study_96s2p"))  # two cells in parallel: twice the current
    assert study.current_discharge_max_a == pytest.approx(2 * r.current_discharge_max_a)


def test_the_shipped_winter_trip_is_within_every_range():
    trip = _reloaded(lambda frame: None)
    assert trip.heater_power_w.max() < default_ranges().heater_power_max_w


def test_a_heater_channel_at_several_times_the_heaters_rating_is_an_error_naming_it():
    def triple(frame):
        frame["heater_power_w"] *= 3.0

    with pytest.raises(DataError, match=r"cabin PTC heater rating.*column 'heater_power_w'") as caught:
        _reloaded(triple)
    assert caught.value.column == "heater_power_w" and caught.value.value > 8250.0
    assert "outside -inf..8250" in str(caught.value) and "config 'i3_tum'" in str(caught.value)


def _peak_at(frame, column: str, peak: float) -> None:
    frame[column] += peak - frame[column].max()  # a sensor offset that puts the maximum at `peak`


@pytest.mark.parametrize(("column", "edit"), [
    ("aircon_power_w", lambda f: f.__setitem__("aircon_power_w", f["aircon_power_w"] + 5000.0)),
    ("battery_current_a", lambda f: f.__setitem__("battery_current_a", f["battery_current_a"] * 4.0)),
    ("battery_voltage_v", lambda f: f.__setitem__("battery_voltage_v", f["battery_voltage_v"] * 0.6)),
    ("battery_temp_c", lambda f: _peak_at(f, "battery_temp_c", 75.0)),  # above 70 degC, within validate's 80
    ("ambient_temp_c", lambda f: _peak_at(f, "ambient_temp_c", 60.0)),  # above 55 degC
])
def test_every_channel_outside_its_physical_range_is_an_error_naming_it(column, edit):
    with pytest.raises(DataError, match="physically implausible") as caught:
        _reloaded(edit)
    assert caught.value.column == column


def test_a_soc_jump_faster_than_the_largest_current_is_an_error():
    def jump(frame):
        soc = frame["soc"].to_numpy().copy()
        soc[len(soc) // 2:] += 0.05  # +5 % in one second: 10800 A in a 60 Ah pack
        frame["soc"] = np.clip(soc, 0.0, 1.0)

    with pytest.raises(DataError, match=r"implausible SOC step: 5\.00 % in 1 s") as caught:
        _reloaded(jump)
    assert caught.value.column == "soc"
