"""No import circles in the package: every `import` / `from ... import` of an ev_gym module, at module level
or inside a function (a lazy import closes a circle just the same), read from the sources with `ast`."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ev_gym", "agents")
# Circles left to the calibration-loop issue (measured/, fitting/: another branch breaks them); each entry is the
# exact set of modules of one circle, so any other circle, or a change to these, fails.
KNOWN_ELSEWHERE = {
    frozenset({"ev_gym.measured.model", "ev_gym.measured.replay"}),
    frozenset({"ev_gym.measured.rebuild", "ev_gym.measured.validate"}),
    frozenset({"ev_gym.fitting.ocv_anchor", "ev_gym.fitting.rc_anchor"}),
}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports (a `from pkg import name` counts `pkg.name` when that is a
    module, else `pkg`)."""
    files = {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in files}
    for module, path in files.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names]
            for target in targets:
                while target and target not in files:
                    target = target.rpartition(".")[0]
                if target and target != module and not module.startswith(target + "."):
                    graph[module].add(target)
    return graph


def circles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(frozenset(component))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_package_has_no_import_circles():
    found = set(circles(import_graph()))
    assert found <= KNOWN_ELSEWHERE, f"import circles: {[sorted(c) for c in found - KNOWN_ELSEWHERE]}"


def test_parameters_import_no_physics():
    graph = import_graph()
    assert not {m for m in graph["ev_gym.model.params"] if m.startswith("ev_gym.model.")}


def test_the_circle_finder_finds_a_circle():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [frozenset({"a", "b", "c"})]
