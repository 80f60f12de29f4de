"""Agent files from elsewhere are data, not code: loading an SB3 zip never unpickles anything in it."""

import base64
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed (pip install 'ev_gym[rl]')")

from ev_gym.envs.observation import N_OBS  # noqa: E402
from ev_gym.errors import ConfigError  # noqa: E402
from ev_gym_agents.hidden_observations import hidden_indices, hide  # noqa: E402
from ev_gym_agents.trained import TRAINED_DIR, TrainedAgents, find  # noqa: E402

AGENT = "preheat-ppo"


class Payload:
    """Unpickling this creates the file `marker` (what a hostile agent file would do, harmlessly)."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _copy_agent(tmp_path: Path, edit_data=None, edit_member=None) -> Path:
    """The shipped preheat-ppo seed-0 agent copied to tmp_path/agents, its `data` JSON and members edited."""
    out = tmp_path / "agents"
    out.mkdir()
    src = TRAINED_DIR / f"{AGENT}_s0.zip"
    shutil.copy(src.with_suffix(".json"), out / f"{AGENT}_s0.json")
    with zipfile.ZipFile(src) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    if edit_data:
        data = json.loads(members["data"])
        edit_data(data)
        members["data"] = json.dumps(data).encode()
    if edit_member:
        edit_member(members)
    with zipfile.ZipFile(out / f"{AGENT}_s0.zip", "w") as archive:
        for name, blob in members.items():
            archive.writestr(name, blob)
    return out


def _pickled(obj) -> dict:
    return {":type:": "<class 'numpy.ndarray'>", ":serialized:": base64.b64encode(pickle.dumps(obj)).decode()}


def test_shipped_agents_load_without_unpickling_and_act_as_sb3s_own_load():
    from stable_baselines3 import PPO

    obs = np.random.default_rng(0).uniform(0.0, 1.0, size=(16, N_OBS)).astype(np.float32)
    for name, group in find().items():
        safe = group[0].load()
        trusted = PPO.load(group[0].zip_path, device="cpu")  # shipped files: trusted, the reference
        assert safe.observation_space == trusted.observation_space and safe.action_space == trusted.action_space
        # an agent trained with hidden entries is shown them hidden (agents/hidden_observations.py)
        seen = hide(obs, hidden_indices(group[0].meta.get("hidden_observations") or []))
        np.testing.assert_array_equal(safe.predict(obs, deterministic=True)[0],
                                      trusted.predict(seen, deterministic=True)[0], err_msg=name)


def test_a_pickle_payload_in_an_agent_file_never_runs(tmp_path):
    from stable_baselines3 import PPO

    marker = tmp_path / "payload_ran"
    agents = _copy_agent(tmp_path, edit_data=lambda d: d.update(_last_obs=_pickled(Payload(marker))))
    PPO.load(agents / f"{AGENT}_s0.zip", device="cpu")  # SB3's own load runs it: the test can tell
    assert marker.exists()
    marker.unlink()
    model, seed = TrainedAgents(directory=agents).load(AGENT, 0)  # what `ev-gym benchmark --agents-dir` calls
    assert not marker.exists() and seed == 0
    assert model.predict(np.zeros(N_OBS, dtype=np.float32), deterministic=True)[0].shape == (1,)


def test_an_unknown_pickled_field_is_refused_naming_it_and_never_runs(tmp_path):
    marker = tmp_path / "payload_ran"
    agents = _copy_agent(tmp_path, edit_data=lambda d: d.update(extra_hook=_pickled(Payload(marker))))
    with pytest.raises(ConfigError, match=r"field 'extra_hook' is pickled"):
        TrainedAgents(directory=agents).load(AGENT, 0)
    assert not marker.exists()


def test_linear_schedules_load_as_sb3s_own_rebuilt_from_their_numbers_and_never_run(tmp_path):
    """An agent trained with "lin_<x>" (agents.train.with_schedules) stores SB3's LinearSchedule pickled: it is
    rebuilt from the numbers in the JSON text, its pickle never runs; a schedule of another shape is refused."""
    from stable_baselines3.common.utils import LinearSchedule

    marker = tmp_path / "payload_ran"
    payload = _pickled(Payload(marker))[":serialized:"]
    linear = {":type:": "<class 'stable_baselines3.common.utils.LinearSchedule'>", ":serialized:": payload,
              "start": 0.0003, "end": 0.0, "end_fraction": 1.0}

    def lin(data):
        data["learning_rate"] = linear
        data["lr_schedule"] = {":type:": "<class 'stable_baselines3.common.utils.FloatSchedule'>",
                               ":serialized:": payload,
                               "value_schedule": "LinearSchedule(start=0.0003, end=0.0, end_fraction=1.0)"}

    model, _ = TrainedAgents(directory=_copy_agent(tmp_path, edit_data=lin)).load(AGENT, 0)
    assert not marker.exists()
    assert isinstance(model.learning_rate, LinearSchedule) and model.learning_rate(0.5) == pytest.approx(1.5e-4)

    def other(data):
        lin(data)
        data["lr_schedule"]["value_schedule"] = "ExpSchedule(start=0.0003)"

    (tmp_path / "b").mkdir()
    with pytest.raises(ConfigError, match="neither a constant nor SB3's LinearSchedule"):
        TrainedAgents(directory=_copy_agent(tmp_path / "b", edit_data=other)).load(AGENT, 0)
    assert not marker.exists()


def test_a_foreign_policy_class_is_refused(tmp_path):
    def foreign(data):
        data["policy_class"]["__module__"] = "evil.policies"

    agents = _copy_agent(tmp_path, edit_data=foreign)
    with pytest.raises(ConfigError, match=r"policy_class from module 'evil.policies'"):
        TrainedAgents(directory=agents).load(AGENT, 0)


def test_a_pickle_payload_in_the_weights_is_refused_and_never_runs(tmp_path):
    import io

    import torch

    marker = tmp_path / "payload_ran"

    def poison(members):
        buffer = io.BytesIO()
        torch.save({"weights": Payload(marker)}, buffer)
        members["policy.pth"] = buffer.getvalue()

    agents = _copy_agent(tmp_path, edit_member=poison)
    with pytest.raises(ConfigError, match="cannot load the ppo agent"):
        TrainedAgents(directory=agents).load(AGENT, 0)
    assert not marker.exists()
