"""Bad input gets a clear error naming the file/field and value, or a documented, reported clamp."""

import numpy as np
import pytest

from ev_gym import simulate
from ev_gym.config import config_from_dict, config_to_dict, load_config, to_toml
from ev_gym.cycles import Cycle
from ev_gym.errors import ConfigError, DataError, TableRangeError
from ev_gym.model.tables import RC_COLS, read_grid


def test_config_round_trip(tmp_path):
    cfg = load_config("study_96s2p")
    path = tmp_path / "c.toml"
    path.write_text(to_toml(cfg))
    assert load_config(path) == cfg
    assert cfg.battery.n_parallel == 2


def test_unknown_config_key_is_named(tmp_path):
    data = config_to_dict(load_config())
    data["vehicle"]["mass_kgs"] = 1500.0
    with pytest.raises(ConfigError, match=r"unknown key vehicle\.mass_kgs"):
        config_from_dict(data, origin="my.toml")


def test_missing_config_key_is_named(tmp_path):
    text = to_toml(load_config("i3_stock")).replace("drag_coeff = 0.29\n", "")
    path = tmp_path / "broken.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"broken\.toml.*missing key vehicle\.drag_coeff"):
        load_config(path)


def test_invalid_parameter_value_is_named():
    data = config_to_dict(load_config())
    data["vehicle"]["diff_efficiency_frac"] = 1.5
    with pytest.raises(ConfigError, match=r"diff_efficiency_frac = 1\.5"):
        config_from_dict(data)


def test_unknown_config_name_lists_shipped():
    with pytest.raises(ConfigError, match="i3_stock"):
        load_config("i4_stock")


@pytest.mark.parametrize("soc", [1.2, -0.1, float("nan"), 90.0])
def test_initial_soc_outside_unit_interval(soc):
    with pytest.raises(ConfigError, match="initial_soc"):
        simulate("udds", ambient_temp_c=25.0, initial_soc=soc)


def test_temperature_beyond_tables_raises_by_default_and_clamp_is_reported():
    with pytest.raises(TableRangeError, match=r"ambient_temp_c = -40.*i3_60ah.*\[-25\.0, 45\.0\]"):
        simulate("udds", ambient_temp_c=-40.0, initial_soc=0.9)
    r = simulate("udds", ambient_temp_c=-40.0, initial_soc=0.9, out_of_range="clamp")
    # every step that starts with the battery below the table's -25 degC is counted (the lumped pack of the
    # default i3_tum warms by ~16 K over UDDS at -40 degC, so the last ~100 steps are inside the table)
    start_temp_c = np.r_[-40.0, r.trace["battery_temp_c"].to_numpy()[:-1]]
    assert r.summary["clamped_steps_temperature"] == int((start_temp_c < -25.0).sum()) > 1000
    assert any("clamped" in note for note in r.summary["notes"])


def test_soc_running_out_of_table_is_caught():
    # US06 from 3 % SOC leaves the table's SOC range during the run
    with pytest.raises(TableRangeError, match="SOC"):
        simulate("us06", ambient_temp_c=25.0, initial_soc=0.03)
    r = simulate("us06", ambient_temp_c=25.0, initial_soc=0.03, out_of_range="clamp")
    assert r.summary["clamped_steps_soc"] > 0


@pytest.mark.parametrize("bad", [np.full(5, 100.0), np.r_[np.zeros(1368), np.nan], -1.0])
def test_per_step_inputs_are_checked(bad):
    with pytest.raises(ConfigError, match="aux_power_w"):
        simulate("udds", ambient_temp_c=25.0, initial_soc=0.9, aux_power_w=bad)


def test_regen_fraction_outside_unit_interval():
    with pytest.raises(ConfigError, match="regen_frac"):
        simulate("udds", ambient_temp_c=25.0, initial_soc=0.9, regen_frac=1.5)


def test_bad_out_of_range_policy():
    with pytest.raises(ConfigError, match="out_of_range"):
        simulate("udds", ambient_temp_c=25.0, initial_soc=0.9, out_of_range="extrapolate")


def test_nan_and_negative_speed_cycles_are_rejected():
    t = np.arange(5.0)
    with pytest.raises(DataError, match="speed"):
        Cycle(name="x", time_s=t, speed_mps=np.array([0, 1, np.nan, 1, 0.0]), grade_rad=np.zeros(5), source="t")
    with pytest.raises(DataError, match="speed"):
        Cycle(name="x", time_s=t, speed_mps=np.array([0, 1, -2, 1, 0.0]), grade_rad=np.zeros(5), source="t")


def test_malformed_battery_table_names_file_and_column(tmp_path):
    path = tmp_path / "rc.csv"
    path.write_text("SoC,Temperature [degC],R0 [Ohm],R1 [Ohm]\n0,25,0.001,0.001\n1,25,0.001,0.001\n")
    with pytest.raises(DataError, match=r"missing column.*rc\.csv.*C1 \[F\]"):
        read_grid(path, RC_COLS)
    path.write_text("SoC,Temperature [degC],R0 [Ohm],R1 [Ohm],C1 [F]\n0,298,0.001,0.001,100\n1,298,x,0.001,100\n")
    with pytest.raises(DataError, match=r"R0 \[Ohm\].*'x'"):
        read_grid(path, RC_COLS)
    path.write_text("SoC,Temperature [degC],R0 [Ohm],R1 [Ohm],C1 [F]\n0,298,0.001,0.001,100\n1,298,0.001,0.001,100\n")
    with pytest.raises(DataError, match="kelvin"):
        read_grid(path, RC_COLS)
    path.write_text("SoC,Temperature [degC],R0 [Ohm],R1 [Ohm],C1 [F]\n0,25,0.001,0.001,100\n50,25,0.001,0.001,100\n")
    with pytest.raises(DataError, match="fraction"):
        read_grid(path, RC_COLS)
