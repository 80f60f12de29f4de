"""The docs say what the code does: generated tables match, and the files the contributor docs name exist."""

import re
from pathlib import Path

import pytest

from ev_gym.envs import spec_docs
from ev_gym.envs.core import REWARD_TERMS
from ev_gym.envs.env import EVColdCycleEnv
from ev_gym.envs.observation import OBS_NAMES, OBS_TABLE

ROOT = Path(__file__).resolve().parents[1]


def test_env_md_tables_are_the_generated_ones():
    text = (ROOT / "docs" / "env.md").read_text()
    found = spec_docs.blocks(text)
    assert set(found) == {"action table", "observation table", "reward table", "vector info table"}, \
        "docs/env.md lost a generated block"
    for name, table in spec_docs.tables().items():
        assert found[name] == table, f"docs/env.md {name} is stale: run python -m ev_gym.envs.spec_docs"


def test_readme_tables_are_the_generated_ones_where_it_has_the_markers():
    for name, content in spec_docs.blocks((ROOT / "README.md").read_text()).items():
        assert content == spec_docs.tables()[name], f"README.md {name} is stale: run python -m ev_gym.envs.spec_docs"


def test_env_docstring_lists_every_observation_and_reward_term():
    doc = EVColdCycleEnv.__doc__
    for i, row in enumerate(OBS_TABLE):
        assert f"| {i} | {row[0]} | {row[1]} |" in doc
    assert len(OBS_NAMES) == 22  # 19 + cabin temperature, set-point, time to departure
    for term in REWARD_TERMS:
        assert f"| {term} |" in doc


def test_sync_replaces_a_stale_block_and_keeps_the_rest():
    stale = "intro\n<!-- generated: reward table (x) -->\n| old |\n<!-- end generated -->\noutro\n"
    new = spec_docs.sync(stale)
    assert new.startswith("intro\n<!-- generated: reward table (x) -->\n| term |") and new.endswith("outro\n")
    assert spec_docs.blocks(new)["reward table"] == spec_docs.tables()["reward table"]


@pytest.mark.parametrize("doc", ["docs/CONTRACTS.md", "docs/architecture.md"])
def test_files_named_by_the_contributor_docs_exist(doc):
    text = (ROOT / doc).read_text()
    missing = []
    for row in re.findall(r"`(ev_gym/[\w/]+\.py)`((?:, `[\w]+\.py`)*)", text):
        first = ROOT / row[0]
        names = [first] + [first.parent / n for n in re.findall(r"`(\w+\.py)`", row[1])]
        missing += [str(p.relative_to(ROOT)) for p in names if not p.exists()]
    for name in re.findall(r"^\w+ +(\w+\.py) ", text, flags=re.M):  # the stage table of architecture.md
        if not (ROOT / "ev_gym" / "model" / name).exists():
            missing.append(f"ev_gym/model/{name}")
    assert not missing, f"{doc} names files that do not exist: {missing}"
