"""One name per quantity: the kernel's layouts are generated from the parameter dataclasses and declared lists."""

import dataclasses

import numpy as np
import pytest
from numba import njit

from ev_gym import config as config_mod
from ev_gym.config import config_to_dict, load_config
from ev_gym.cycles import load
from ev_gym.envs.observation import OBS, OBS_NAMES
from ev_gym.model import kernel
from ev_gym.model.layout import (
    INPUT_NAMES,
    N_OUT,
    N_PARAM,
    OUT_NAMES,
    PARAM,
    PARAM_DERIVED,
    STATE_NAMES,
    O,
    P,
    S,
    U,
    namespace,
    numeric_fields,
    param_namespace,
)
from ev_gym.model.pack import config_values, initial_state, pack
from ev_gym.model.params import SECTION_CLASSES, ModelConfig, VehicleParams


@pytest.mark.parametrize("config_name", ["i3_stock", "study_96s2p"])
def test_every_numeric_config_field_is_in_the_parameter_vector_under_its_own_name(config_name):
    cfg = load_config(config_name)
    p = pack(cfg).p
    checked = 0
    for section, cls in SECTION_CLASSES.items():
        for name in numeric_fields(cls) + PARAM_DERIVED.get(section, ()):
            index = getattr(getattr(P, section), name)
            assert PARAM[f"{section}.{name}"] == index
            assert p[index] == float(getattr(getattr(cfg, section), name)), f"{section}.{name}"
            checked += 1
    assert checked == len(config_values(cfg)) > 50


def test_string_fields_stay_out_of_the_parameter_vector_and_every_other_field_is_in():
    # tables (tuple fields, e.g. [bms] charge_envelope_w) are packed into `tab`, not the parameter vector
    for section, cls in SECTION_CLASSES.items():
        for f in dataclasses.fields(cls):
            scalar = f.type != "str" and not f.type.startswith("tuple")
            assert (f"{section}.{f.name}" in PARAM) == scalar, f"{section}.{f.name}"


def test_derived_quantities_are_named_properties_of_their_section():
    for section, names in PARAM_DERIVED.items():
        cls = SECTION_CLASSES[section]
        for name in names:
            assert isinstance(getattr(cls, name), property), f"{cls.__name__}.{name}"
            assert name not in {f.name for f in dataclasses.fields(cls)}


def test_layout_indices_are_unique_and_dense():
    assert sorted(PARAM.values()) == list(range(N_PARAM))
    assert sorted(S) == list(range(len(STATE_NAMES)))
    assert len(set(OUT_NAMES)) == len(OUT_NAMES) == N_OUT
    assert len(set(OBS_NAMES)) == len(OBS_NAMES) and list(OBS) == list(range(len(OBS_NAMES)))


def test_a_duplicate_name_is_an_error_naming_it():
    with pytest.raises(ValueError, match=r"duplicate names \['soc'\]"):
        namespace("S", ["speed_mps", "soc", "soc"])


def test_adding_a_parameter_needs_only_a_dataclass_field_and_a_config_key(monkeypatch):
    # a new vehicle field, declared once in the dataclass ...
    extended = dataclasses.make_dataclass("VehicleParamsPlus", [("tyre_pressure_pa", float, 2.5e5)],
                                          bases=(VehicleParams,), frozen=True, slots=True, kw_only=True)
    sections = {**SECTION_CLASSES, "vehicle": extended}
    space, n = param_namespace(sections)
    # ... appears in the kernel's parameter layout under the same name,
    assert space.vehicle.tyre_pressure_pa == space.vehicle.mass_kg + len(numeric_fields(VehicleParams))
    assert n == N_PARAM + 1
    # and the config loader takes its key (every key of the section is required, so it is one line per file).
    data = config_to_dict(ModelConfig())
    data["vehicle"]["tyre_pressure_pa"] = 2.2e5
    monkeypatch.setitem(config_mod.SECTION_CLASSES, "vehicle", extended)
    cfg = config_mod.config_from_dict(data)
    assert cfg.vehicle.tyre_pressure_pa == 2.2e5


def test_named_indices_compile_to_constant_offsets():
    @njit
    def read_mass(p):
        return p[P.vehicle.mass_kg] + p[P.battery.pack_capacity_as]

    p = np.arange(float(N_PARAM))
    assert read_mass(p) == P.vehicle.mass_kg + P.battery.pack_capacity_as
    ir = read_mass.inspect_llvm(read_mass.signatures[0])
    for index in (P.vehicle.mass_kg, P.battery.pack_capacity_as):
        if index:
            assert f"i64 {8 * index}" in ir  # a fixed byte offset: numba folded the NamedTuple attribute


def _cases():
    """(state, step inputs) covering hold, traction, braking, cold limiting and the plugged window."""
    cases = []
    for temp_c, v0, v1, grid in ((25.0, 0.0, 0.0, 0.0), (25.0, 5.0, 8.0, 0.0), (-20.0, 20.0, 24.0, 0.0),
                                 (-20.0, 20.0, 14.0, 0.0), (0.0, 10.0, 6.0, 0.0), (-10.0, 0.0, 0.0, 1.0)):
        s = initial_state(speed_mps=v0, soc=0.9, battery_temp_c=temp_c)
        cases.append((s, kernel.inputs(target_now_mps=v0, target_next_mps=v1, grade_rad=0.01, ambient_temp_c=temp_c,
                                       extra_load_w=500.0, battery_heater_request_w=1000.0, regen_frac=0.7,
                                       grid_supply=grid, dt_s=1.0)))
    return cases


def test_solve_step_writes_every_quantity_of_the_step_record_and_leaves_the_state():
    model = pack(ModelConfig())
    for s, u in _cases():
        o = np.full(N_OUT, np.nan)
        before = s.copy()
        kernel.solve_step(model.p, model.tab, s, u, o)
        missing = [OUT_NAMES[i] for i in np.flatnonzero(np.isnan(o))]
        assert not missing, f"inputs {u}: not written {missing}"
        np.testing.assert_array_equal(s, before)
        # and step == solve_step + advance: the same record
        o_step = np.full(N_OUT, np.nan)
        kernel.step(model.p, model.tab, s, u, o_step)
        np.testing.assert_array_equal(o_step, o)


def test_charge_current_probe_equals_the_full_solve_step_along_a_cold_drive():
    model = pack(ModelConfig())
    speed = load("us06").speed_mps
    s = initial_state(speed_mps=float(speed[0]), soc=0.95, battery_temp_c=-15.0)
    o, full, fast = np.zeros(N_OUT), np.zeros(N_OUT), np.zeros(N_OUT)
    charging = 0
    for k in range(speed.size - 1):
        u = kernel.inputs(target_now_mps=speed[k], target_next_mps=speed[k + 1], ambient_temp_c=-15.0, dt_s=1.0)
        kernel.solve_step(model.p, model.tab, s, u, full)
        expected = max(0.0, -full[O.battery_current_a])
        assert kernel.probe_charge_current_a(model.p, model.tab, s, u, fast) == expected
        charging += expected > 0
        u[U.regen_frac] = 0.5
        kernel.step(model.p, model.tab, s, u, o)
    assert charging > 50  # the braking branch of the probe was exercised



def test_kernel_stage_list_is_the_call_order_of_step():
    import inspect
    import re

    body = inspect.getsource(kernel.demand_stages) + inspect.getsource(kernel.response_stages)
    called = re.findall(r"^    (\w+)\(p, tab, s, o\)", body, flags=re.M)
    assert tuple(called) == kernel.STAGES
    advances = re.findall(r"^    (\w+)\(p, s, o\)", inspect.getsource(kernel.advance_state), flags=re.M)
    assert tuple(advances) == kernel.ADVANCES
    for name in kernel.STAGES + kernel.ADVANCES:  # each lives in the file of its component
        assert getattr(kernel, name).__module__.startswith("ev_gym.model.")


def test_every_step_input_is_recorded_under_its_name():
    model = pack(ModelConfig())
    u = kernel.inputs(**{name: 0.25 + i for i, name in enumerate(INPUT_NAMES) if name != "dt_s"}, dt_s=1.0)
    o = np.zeros(N_OUT)
    kernel.solve_step(model.p, model.tab, initial_state(speed_mps=0.0, soc=0.9, battery_temp_c=20.0), u, o)
    recorded = {"target_next_mps": "target_speed_mps", "regen_frac": "regen_frac_request"}
    for name in INPUT_NAMES:
        assert o[OUT_NAMES.index(recorded.get(name, name))] == u[getattr(U, name)], name
    with pytest.raises(ValueError, match="unknown input"):
        kernel.inputs(heater_w=1.0)
