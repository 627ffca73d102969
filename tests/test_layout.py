"""The layout stays true: dependencies point one way, and no module imports itself in a circle.

Every import statement counts, including the ones inside functions (read with ``ast``, nothing
is imported here)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("planner_service", "clients")

# Each layer of planner_service may use the layers to its right, never to its left.
LAYERS = ["planner_service.cli", "planner_service.tools", "planner_service.service", "planner_service.ros2",
          "planner_service.planning",
          "planner_service.protocol"]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def all_modules() -> dict[str, Path]:
    return {module_name(p): p for package in PACKAGES for p in (REPO / package).rglob("*.py")}


def imported_modules(path: Path, name: str, known: set[str]) -> set[str]:
    """The modules of ours that ``path`` imports (``from pkg import sub`` counts as ``pkg.sub``)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            targets = [f"{base}.{alias.name}" for alias in node.names]  # a name, or a submodule
        else:
            continue
        for target in targets:
            while target and target not in known:  # an attribute of a module: count the module
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def import_graph() -> dict[str, set[str]]:
    modules = all_modules()
    return {name: imported_modules(path, name, set(modules)) for name, path in modules.items()}


def layer_of(module: str) -> int | None:
    for i, layer in enumerate(LAYERS):
        if module == layer or module.startswith(layer + "."):
            return i
    return None


def test_the_graph_sees_the_imports_it_should():
    graph = import_graph()
    assert "planner_service.planning.maps" in graph["planner_service.planning.catalog"]
    assert "planner_service.planning.seeding" in graph["planner_service.planning.pipeline"]  # `from pkg import mod`
    assert "planner_service.planning.pipeline" in graph["planner_service.planning"]  # inside a function
    assert "planner_service.service.client" in graph["clients.controller"]


def test_planner_service_never_imports_clients():
    offenders = {m: sorted(i for i in imports if i.startswith("clients"))
                 for m, imports in import_graph().items() if m.startswith("planner_service")}
    assert {m: i for m, i in offenders.items() if i} == {}


@pytest.mark.parametrize("module", [m for m in LAYERS if m != "planner_service.cli"])
def test_each_layer_uses_only_the_layers_below_it(module):
    mine = layer_of(module)
    wrong = {m: sorted(i for i in imports if (layer_of(i) or len(LAYERS)) < mine)
             for m, imports in import_graph().items() if layer_of(m) == mine}
    assert {m: i for m, i in wrong.items() if i} == {}


def test_the_core_and_the_contract_know_nothing_of_zenoh():
    for name, path in all_modules().items():
        if layer_of(name) in (LAYERS.index("planner_service.planning"), LAYERS.index("planner_service.protocol")):
            tree = ast.parse(path.read_text())
            imported = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
            imported |= {(n.module or "").split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
            assert "zenoh" not in imported, name


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, str] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        state[node] = "done"
        stack.pop()
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_a_submodule_import_does_not_count_as_importing_its_package():
    assert "planner_service.planning" not in import_graph()["planner_service.planning.pipeline"]


def test_no_import_cycle():
    assert find_cycle(import_graph()) is None


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def defines_main(tree: ast.Module) -> bool:
    return any(isinstance(n, ast.FunctionDef) and n.name == "main" for n in tree.body)


def test_argparse_lives_only_in_programs_and_their_flags():
    """Library code takes settings as data: only a program (a module with a ``main``) or a module
    of flags (``*flags.py``) knows the command line."""
    offenders = []
    for name, path in all_modules().items():
        tree = ast.parse(path.read_text())
        uses = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names} | \
               {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        if "argparse" in uses and not (defines_main(tree) or path.stem.endswith("flags")):
            offenders.append(name)
    assert offenders == []


def exits_outside_main(tree: ast.Module) -> list[int]:
    """Lines that raise SystemExit or call sys.exit outside a function named ``main``."""
    lines = []

    def visit(node: ast.AST, in_main: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inside = in_main or (isinstance(child, ast.FunctionDef) and child.name == "main")
            if isinstance(child, ast.Call):
                named = ast.unparse(child.func)
            elif isinstance(child, ast.Raise) and isinstance(child.exc, ast.Name):  # raise SystemExit
                named = child.exc.id
            else:
                named = ""
            if named in ("SystemExit", "sys.exit", "exit") and not inside:
                lines.append(child.lineno)
            visit(child, inside)

    visit(tree, False)
    return lines


def test_only_a_programs_main_exits():
    """Library code raises ValueError or PlanningError; a program's main turns them into an exit code."""
    offenders = {name: lines for name, path in all_modules().items()
                 if (lines := exits_outside_main(ast.parse(path.read_text())))}
    assert offenders == {}


def test_the_exit_finder_finds_an_exit_outside_main():
    tree = ast.parse("import sys\ndef helper():\n    raise SystemExit(2)\ndef main():\n    sys.exit(0)\n"
                     "def other():\n    sys.exit(1)\n")
    assert exits_outside_main(tree) == [3, 7]
