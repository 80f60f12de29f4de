"""The calibration side of the package (ev_gym.measured, ev_gym.fitting) has no import circles, counting the
imports inside functions too, and no module there is named like a command it is not (issue 20 item 6)."""

from __future__ import annotations

import ast
from pathlib import Path

import ev_gym

ROOT = Path(ev_gym.__file__).parent
PACKAGES = ("measured", "fitting")


def _module(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def import_graph() -> dict[str, set[str]]:
    """module -> the ev_gym.measured / ev_gym.fitting modules it imports anywhere in its source."""
    files = [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")]
    known = {_module(p) for p in files}
    graph: dict[str, set[str]] = {}
    for p in files:
        mod, deps = _module(p), set()
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            deps |= {n for n in names if n in known and n != mod and not mod.startswith(n + ".")}
        graph[mod] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every elementary circle found by a depth-first search (each reported once, from its first module)."""
    found, seen = [], set()

    def visit(node, path):
        for nxt in sorted(graph.get(node, ())):
            if nxt in path:
                cyc = path[path.index(nxt):]
                key = frozenset(cyc)
                if key not in seen:
                    seen.add(key)
                    found.append([*cyc, nxt])
            elif len(path) < 12:
                visit(nxt, [*path, nxt])

    for start in sorted(graph):
        visit(start, [start])
    return found


def test_the_cycle_finder_finds_a_hand_made_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_measured_and_fitting_have_no_import_circles():
    graph = import_graph()
    assert "ev_gym.measured.pipeline" in graph and "ev_gym.fitting.ocv_anchor" in graph
    assert cycles(graph) == []


def test_trip_repair_is_not_named_validate():
    names = {p.stem for pkg in PACKAGES for p in (ROOT / pkg).glob("*.py")}
    assert {"validate", "loop", "report", "model"}.isdisjoint(names)
    assert {"trip_repair", "pipeline", "loop_report", "loop_markdown", "calibrated_model"} <= names
