"""Generated spec tables: the env docstring and the docs take the action, observation and reward tables from the code.

`python -m ev_gym.envs.spec_docs` rewrites every marked block in docs/env.md (and README.md, if it has the
markers); `python -m ev_gym.envs.spec_docs --check` exits 1 when a block differs. A block is

    <!-- generated: observation table (python -m ev_gym.envs.spec_docs) -->
    ...
    <!-- end generated -->

tests/test_spec_docs.py fails when a document and the code disagree.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from pathlib import Path

from ev_gym.envs.observation import observation_table_md, reward_table_md
from ev_gym.envs.tasks import action_table_md

ROOT = Path(__file__).resolve().parents[2]
DOCUMENTS = (ROOT / "docs" / "env.md", ROOT / "README.md")
END = "<!-- end generated -->"


def tables() -> dict[str, str]:
    """Block name -> generated markdown."""
    from ev_gym.envs.env import RewardWeights
    from ev_gym.envs.vector_env import info_table_md

    defaults = {f.name: f.default for f in dataclasses.fields(RewardWeights)}
    return {"action table": action_table_md(), "observation table": observation_table_md(),
            "reward table": reward_table_md(defaults), "vector info table": info_table_md()}


def _pattern(name: str) -> re.Pattern:
    return re.compile(r"(<!-- generated: " + re.escape(name) + r"[^>]*-->\n)(.*?)(" + re.escape(END) + ")", re.S)


def blocks(text: str) -> dict[str, str]:
    """Block name -> current content of the marked blocks in `text`."""
    return {name: m.group(2).rstrip("\n") for name in tables() if (m := _pattern(name).search(text))}


def sync(text: str) -> str:
    """`text` with every marked block replaced by the generated table."""
    for name, table in tables().items():
        text = _pattern(name).sub(lambda m, t=table: m.group(1) + t + "\n" + m.group(3), text)
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report documents that differ (exit 1)")
    args = parser.parse_args(argv)
    stale = []
    for path in DOCUMENTS:
        if not path.exists():
            continue
        text = path.read_text()
        new = sync(text)
        if new != text:
            stale.append(path)
            if not args.check:
                path.write_text(new)
    for path in stale:
        print(f"{path}: {'differs from the code' if args.check else 'updated'}")
    return 1 if (stale and args.check) else 0


if __name__ == "__main__":
    sys.exit(main())
