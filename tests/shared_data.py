"""Where the tests find `../shared` (the full measured data beside the repository; not shipped, not in a fresh clone).

A test that needs a file from it takes the marker `needs_shared("data", "tum_bmw_i3", ...)`: it skips with a
reason naming the missing path, so a run without ../shared says what it left out. The tests of the shipped
subsets (ev_gym/data) need nothing from here.
"""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED_ROOT = Path(__file__).resolve().parents[2] / "shared"


def shared_path(*parts: str) -> Path:
    """The path `../shared/<parts>` beside the repository (it may not exist)."""
    return SHARED_ROOT.joinpath(*parts)


def missing_reason(path: Path) -> str:
    """The skip reason for a missing ../shared path."""
    return f"needs {path} (../shared, the full measured data beside the repository, is not there)"


def needs_shared(*parts: str) -> pytest.MarkDecorator:
    """skipif the path `../shared/<parts>` does not exist, with a reason naming it."""
    path = shared_path(*parts)
    return pytest.mark.skipif(not path.exists(), reason=missing_reason(path))
