"""Data files shipped with ev_gym, found through `importlib.resources` from the installed package.

The repository keeps its data at the top level (`configs/`, `configs/agents/`, `cycles/`); the build maps those
folders into the package as `ev_gym.resources.configs`, `ev_gym.resources.configs.agents` and
`ev_gym.resources.cycles` (pyproject.toml `package-dir`), so a wheel, an sdist install and an editable checkout
all read the same files through the same lookup, never through the working directory or the repository layout.
The data inside ev_gym/ (ev_gym/data/, ev_gym/benchmark/*.json) and the shipped agents (ev_gym_agents/trained)
are found the same way with `package_dir`.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def package_dir(package: str) -> Path:
    """The folder of an installed (sub)package that ships data files, as a file-system path (the loaders glob,
    stat and memory-map files, so a zipped install without a folder on disk is refused with a clear error)."""
    root = files(package)
    if not isinstance(root, Path):
        raise RuntimeError(f"{package} is not installed as a folder on disk ({root!r}); install ev_gym from a "
                           "wheel or sdist with pip (not zipped) to use its shipped data")
    return root


def portable_source(path: str | Path) -> str:
    """How a file is named in a record meant to travel (an agent's JSON, a report): a shipped data file by its
    path in the repository (e.g. 'configs/agents/preheat_ppo.toml'), any other file as given."""
    resolved = Path(path).resolve()
    for top, folder in (("configs", configs_dir()), ("cycles", cycles_dir())):
        if resolved.is_relative_to(folder.resolve()):
            return str(Path(top) / resolved.relative_to(folder.resolve()))
    return str(path)


def configs_dir() -> Path:
    """The shipped model configs and the benchmark protocol (the repository's configs/)."""
    return package_dir("ev_gym.resources.configs")


def agent_configs_dir() -> Path:
    """The shipped agent (training) configs (the repository's configs/agents/)."""
    return package_dir("ev_gym.resources.configs.agents")


def cycles_dir() -> Path:
    """The shipped drive cycles and their provenance (the repository's cycles/)."""
    return package_dir("ev_gym.resources.cycles")
