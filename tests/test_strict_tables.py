"""The one strict table -> dataclass loader behind the model config, the benchmark protocol and agent configs."""

from __future__ import annotations

import pytest

from agents import config as agent_config
from ev_gym.benchmark.protocol import protocol_from_dict
from ev_gym.config import config_from_dict, config_to_dict, load_config
from ev_gym.errors import ConfigError

BASE_PROTOCOL = {"held_out_cycles": "test", "temps_c": [0.0], "seeds": 1, "tasks": {"preheat": {}}}


def _model_dict() -> dict:
    return config_to_dict(load_config())


def test_a_renamed_model_key_names_its_new_spelling():
    data = _model_dict()
    data["thermal"]["heater_power_max_w"] = data["thermal"].pop("battery_heater_power_max_w")
    with pytest.raises(ConfigError, match=r"^f\.toml: unknown key thermal\.heater_power_max_w \(renamed: "
                                          r"thermal\.heater_power_max_w is now thermal\.battery_heater_power_max_w\)"):
        config_from_dict(data, origin="f.toml")


def test_values_are_checked_against_the_declared_types():
    data = _model_dict()
    data["vehicle"]["mass_kg"] = True
    with pytest.raises(ConfigError, match=r"f\.toml: vehicle\.mass_kg = True: must be a number"):
        config_from_dict(data, origin="f.toml")
    with pytest.raises(ConfigError, match=r"p\.toml: \[mpc\]\.horizon_s = '1': must be a number"):
        protocol_from_dict({**BASE_PROTOCOL, "mpc": {"horizon_s": "1"}}, origin="p.toml")
    with pytest.raises(ConfigError, match=r"unknown top-level key 'extra'"):
        config_from_dict({**_model_dict(), "extra": 1}, origin="f.toml")


def test_list_values_of_tuple_fields_become_tuples():
    mpc = protocol_from_dict({**BASE_PROTOCOL, "mpc": {"battery_heater_shares": [0.0, 1.0]}}).mpc
    assert mpc.battery_heater_shares == (0.0, 1.0)


def test_train_table_errors_name_the_file_and_key():
    base = {"name": "x", "task": "preheat", "algo": "ppo"}
    with pytest.raises(ConfigError, match=r"a\.toml: \[train\]\.n_envs = 0: must be >= 1"):
        agent_config.config_from_dict({**base, "train": {"n_envs": 0}}, origin="a.toml")
    with pytest.raises(ConfigError, match=r"a\.toml: \[train\]\.n_envs = 2\.5: must be an integer"):
        agent_config.config_from_dict({**base, "train": {"n_envs": 2.5}}, origin="a.toml")
