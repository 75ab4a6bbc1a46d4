"""The house's floors: the foundation (pipeline) imports no phase, each phase imports only the
foundation and the phases below it, the command line (orthosis) stands on top, and no module
imports itself round a cycle.  Every import counts, function-level ones included; only imports
under ``if TYPE_CHECKING:`` (never executed) are left out."""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import REPO

# package -> the packages it may import (besides itself)
BELOW: dict[str, set[str]] = {
    "pipeline": set(),
    "reconstruction": {"pipeline"},
    "mechanics": {"pipeline"},
    "design": {"pipeline", "mechanics", "reconstruction"},
    "fabrication": {"pipeline", "mechanics", "reconstruction", "design"},
    "report": {"pipeline", "mechanics", "reconstruction", "design", "fabrication"},
    # the stage graph: every stage's inputs, outputs and command (the rules and the studio use it)
    "stagegraph": {"pipeline", "mechanics", "reconstruction", "design", "fabrication"},
    "studio": {"pipeline", "mechanics", "reconstruction", "design", "fabrication", "stagegraph"},
    "orthosis": {"pipeline", "mechanics", "reconstruction", "design", "fabrication", "report", "stagegraph", "studio"},
}


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in BELOW:
        for path in sorted((REPO / pkg).rglob("*.py")):
            parts = list(path.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imported(tree: ast.AST, module: str, is_package: bool):
    """Dotted names imported anywhere in ``tree`` (relative imports resolved), except under TYPE_CHECKING."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node):
            stack.extend(node.orelse)
            continue
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            yield name
            yield from (f"{name}.{a.name}" for a in node.names)
        stack.extend(ast.iter_child_nodes(node))


def import_graph() -> dict[str, set[str]]:
    """module -> the project modules it imports."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, path in mods.items():
        for name in _imported(ast.parse(path.read_text(), str(path)), m, path.name == "__init__.py"):
            if name.split(".")[0] not in BELOW:
                continue
            while name and name not in mods:
                name = name.rpartition(".")[0]
            if name and name != m:
                graph[m].add(name)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_no_import_points_upward():
    upward = sorted(f"{m} -> {t}" for m, targets in import_graph().items() for t in targets
                    if t.split(".")[0] != m.split(".")[0] and t.split(".")[0] not in BELOW[m.split(".")[0]])
    assert not upward, "imports that point up a floor:\n" + "\n".join(upward)


def test_no_import_cycle():
    assert _cycles(import_graph()) == []


def test_the_checker_sees_a_cycle_and_an_upward_import():
    """The checks above can fail: a made-up graph with both faults is caught."""
    fake = {"design.a": {"design.b"}, "design.b": {"design.a", "fabrication.x"}, "fabrication.x": set()}
    assert _cycles(fake) == [["design.a", "design.b"]]
    assert "fabrication" not in BELOW["design"]


def test_function_level_imports_count():
    tree = ast.parse("def f():\n    from design import unfold\nif TYPE_CHECKING:\n    import fabrication.stage\n")
    names = set(_imported(tree, "design.x", False))
    assert "design.unfold" in names and "fabrication.stage" not in names
