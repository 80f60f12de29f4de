"""Test helper: a benchmark policy provider whose episodes after the first FREE_EPISODES wait at a gate.

Used by the Ctrl-C tests (tests/test_benchmark.py, tests/test_ray.py) to interrupt a run that cannot have
finished, whatever the machine's speed or load: policy `gated` (task regen_blend, the stock controls) takes a
numbered ticket at the start of every episode (an O_EXCL file in the provider's directory, shared by all worker
processes); tickets 0..FREE_EPISODES-1 run through, every later episode waits until the test opens the gate
(a file `open` in the directory), or fails after GATE_TIMEOUT_S. Registered through a dist-info folder on
PYTHONPATH (`install`), as an installed provider would be.
"""

from __future__ import annotations

import itertools
import os
import time
from dataclasses import dataclass
from pathlib import Path

FREE_EPISODES = 3
GATE_TIMEOUT_S = 900.0


def install(site: Path) -> dict[str, str]:
    """Register this module's provider as `gated` in a dist-info folder under `site`; returns the environment
    (PYTHONPATH: `site` and this folder) for the `ev-gym` subprocess."""
    dist = site / "gated_provider-0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: gated-provider\nVersion: 0\n")
    (dist / "entry_points.txt").write_text("[ev_gym.policy_providers]\ngated = gated_provider:GatedAgents\n")
    path = os.pathsep.join([str(site), str(Path(__file__).resolve().parent), os.environ.get("PYTHONPATH", "")])
    return {"PYTHONPATH": path.rstrip(os.pathsep)}


def open_gate(directory: Path) -> None:
    (directory / "open").touch()


class GatedPolicy:
    def __init__(self, directory: Path):
        from ev_gym.envs.policies import StockPolicy

        self.directory = directory
        self.stock = StockPolicy("regen_blend")

    def reset(self) -> None:
        """A new episode: take the next ticket; wait at the gate unless it is one of the free ones."""
        for ticket in itertools.count():
            try:
                os.close(os.open(self.directory / f"ticket_{ticket}", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
                break
            except FileExistsError:
                continue
        deadline = time.monotonic() + GATE_TIMEOUT_S
        while ticket >= FREE_EPISODES and not (self.directory / "open").exists():
            if time.monotonic() > deadline:
                raise RuntimeError(f"gated episode {ticket}: the gate was never opened")
            time.sleep(0.05)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.stock.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


@dataclass(frozen=True, slots=True)
class GatedAgents:
    """The provider (`directory`: the benchmark's --agents-dir, here the gate's folder)."""

    directory: Path | None = None

    def describe(self) -> str:
        return f"gated test policy in {self.directory}"

    def tasks(self) -> dict[str, str]:
        return {"gated": "regen_blend"}

    def load(self, name: str, seed_index: int):
        return GatedPolicy(Path(self.directory)), seed_index
