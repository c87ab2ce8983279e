"""The house drawn from the imports: no import cycle among darwind's modules or its packages, and
the rules between the floors (protocol imports nothing of darwind; darwind.cpg does no I/O;
the hardware layer, darwind.bus, does not import the simulator).

The graph is read from the source (an AST walk over darwind/ and protocol/), not from what an
interpreter happens to import: every import statement counts, at the top of a module, inside a
function or under TYPE_CHECKING, since each is a dependency a reader has to follow. Importing
``a.b.c`` also runs the packages ``a.b`` and ``a`` (their ``__init__``), so those are edges too,
except to the importing module's own parent packages, which are always initialised first. A
package here is ``darwind.X`` (a subpackage or a top-level module) or ``protocol``.

The cycles that remain while the code is being restructured are listed below, edge by edge,
with who removes them. The test fails on a cycle edge that is not listed, and on a listed edge
that no longer lies on a cycle: then the list is out of date and must lose it.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
ROOTS = ("darwind", "protocol")

Graph = dict[str, set[str]]

# Edges that lie on an import cycle today, each with the import that makes it: none. A new one
# fails the test below; one that must stay for a while goes here with its reason.
KNOWN_MODULE_CYCLE_EDGES: dict[tuple[str, str], str] = {}
KNOWN_PACKAGE_CYCLE_EDGES: dict[tuple[str, str], str] = {}
# darwind.cpg's modules that do I/O, and why they still may.
KNOWN_IO_IN_CPG = {
    "darwind.cpg.trace": "the cpg-trace command (CSV and plots) inside darwind.cpg",
}
# What darwind.cpg may import from outside itself: the settings' key language (no I/O).
PURE_FOR_THE_CPG = frozenset({"darwind.settings", "darwind.settings.keys"})
# What doing I/O or reading a clock takes: darwind.cpg imports none of these.
IO_MODULES = frozenset({
    "asyncio", "csv", "datetime", "fcntl", "io", "logging", "matplotlib", "mmap", "multiprocessing",
    "os", "select", "selectors", "serial", "shutil", "signal", "socket", "sqlite3", "subprocess",
    "sys", "tempfile", "termios", "threading", "time", "tty", "urllib", "cv2", "mujoco"})


def modules() -> dict[str, Path]:
    """Every module of darwind and protocol by dotted name (a package by its own name)."""
    found = {}
    for root in ROOTS:
        for path in sorted((REPO / root).rglob("*.py")):
            parts = list(path.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def imported_names(module: str, source: str, is_package: bool = False) -> list[str]:
    """The dotted names the source of `module` imports, relative imports resolved; for
    `from X import a` both X and X.a (a module, or a name in X: module_graph tells)."""
    names = []
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source, module)):
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(filter(None, (*anchor, base)))
            names.append(base)
            names.extend(f"{base}.{alias.name}" for alias in node.names)
    return names


def module_graph() -> tuple[Graph, dict[str, set[str]]]:
    """darwind's and protocol's modules, each with the modules it imports; and each module
    with the outside top-level names it imports (numpy, time, ...)."""
    known = modules()
    graph: Graph = defaultdict(set)
    outside: dict[str, set[str]] = defaultdict(set)
    for module, path in known.items():
        graph[module]
        own_parents = {module.rsplit(".", k)[0] for k in range(1, module.count(".") + 1)}
        for name in imported_names(module, path.read_text(), path.name == "__init__.py"):
            top = name.partition(".")[0]
            if top not in ROOTS:
                outside[module].add(top)
                continue
            if name not in known:      # `from X import a` where a is a name in X
                continue
            targets = {name.rsplit(".", k)[0] for k in range(name.count(".") + 1)}
            graph[module] |= targets - own_parents - {module}
    return dict(graph), dict(outside)


def package_of(module: str) -> str:
    """darwind.X for darwind's modules, protocol for protocol's."""
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "darwind" else parts[0]


def package_graph(graph: Graph) -> Graph:
    """The module graph seen from the packages (edges inside a package dropped)."""
    packages: Graph = defaultdict(set)
    for module, targets in graph.items():
        packages[package_of(module)] |= {package_of(t) for t in targets} - {package_of(module)}
    return dict(packages)


def components(graph: Graph) -> list[set[str]]:
    """The strongly connected components with more than one node (Tarjan, iteratively)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    component = set()
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.add(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(component)
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(graph.get(child, ())))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return found


def cycle_edges(graph: Graph) -> set[tuple[str, str]]:
    """The edges that lie on a cycle: both ends in one strongly connected component."""
    edges = set()
    for component in components(graph):
        edges |= {(a, b) for a in component for b in graph[a] if b in component}
    return edges


def via(graph: Graph, source: str, target: str) -> list[str]:
    """The module imports that make the package edge source -> target, for messages (not the
    packages a dotted import runs on the way)."""
    found = []
    for a, bs in sorted(graph.items()):
        ends = {b for b in bs if package_of(a) == source and package_of(b) == target}
        found += [f"{a} -> {b}" for b in sorted(ends)
                  if not any(other.startswith(b + ".") for other in ends)]
    return found


def check_cycles(found: set[tuple[str, str]], known: dict[tuple[str, str], str],
                 explain) -> None:
    new = sorted(found - known.keys())
    gone = sorted(known.keys() - found)
    problems = [f"new import cycle edge {a} -> {b} ({explain(a, b)})" for a, b in new]
    problems += [f"{a} -> {b} is no longer on a cycle: take it off the known list"
                 for a, b in gone]
    assert not problems, "\n".join(problems)


@pytest.fixture(scope="module")
def graph() -> Graph:
    return module_graph()[0]


def test_no_module_is_on_an_import_cycle(graph: Graph) -> None:
    check_cycles(cycle_edges(graph), KNOWN_MODULE_CYCLE_EDGES, lambda a, b: f"{a} imports {b}")


def test_no_package_is_on_an_import_cycle(graph: Graph) -> None:
    check_cycles(cycle_edges(package_graph(graph)), KNOWN_PACKAGE_CYCLE_EDGES,
                 lambda a, b: ", ".join(via(graph, a, b)))


def test_protocol_imports_nothing_of_darwind(graph: Graph) -> None:
    leaks = [f"{a} -> {b}" for a, bs in graph.items() if package_of(a) == "protocol"
             for b in bs if package_of(b) != "protocol"]
    assert not leaks, leaks


def test_the_cpg_imports_no_io_and_nothing_else_of_darwind(graph: Graph) -> None:
    """darwind.cpg may declare its parameters with the settings' pure key language, nothing
    else of darwind; neither does I/O (sys only for float_info)."""
    outside = module_graph()[1]
    cpg = [m for m in graph if package_of(m) == "darwind.cpg"]
    assert "darwind.cpg.core" in cpg
    pure = set(cpg) | PURE_FOR_THE_CPG
    for module in set(cpg) - KNOWN_IO_IN_CPG.keys():
        assert graph[module] <= pure, graph[module] - pure
    assert graph["darwind.settings.keys"] <= pure
    assert outside.get("darwind.settings.keys", set()) & IO_MODULES <= {"sys"}
    doing_io = {m: sorted(outside.get(m, set()) & IO_MODULES) for m in cpg}
    doing_io = {m: names for m, names in doing_io.items() if names}
    assert doing_io.keys() == KNOWN_IO_IN_CPG.keys(), doing_io


def test_the_bus_does_not_import_the_simulator(graph: Graph) -> None:
    assert not [f"{a} -> {b}" for a, bs in graph.items() if package_of(a) == "darwind.bus"
                for b in bs if package_of(b) == "darwind.sim"]


def test_the_walk_sees_every_kind_of_import() -> None:
    """Imports at the top, in a function, under TYPE_CHECKING, relative ones (a walk that missed
    some would let the tests above pass on a graph with holes)."""
    source = """if True:
        import a.b
        from c import d, e
        from . import sibling
        from ..up import thing
        if TYPE_CHECKING:
            from f import g
        def h():
            import i
    """
    assert sorted(imported_names("darwind.x.y", source)) == sorted([
        "a.b", "c", "c.d", "c.e", "darwind.x", "darwind.x.sibling", "darwind.up",
        "darwind.up.thing", "f", "f.g", "i"])
    assert "darwind.x.y.z" in imported_names("darwind.x.y", "from . import z", is_package=True)


def test_a_dotted_import_runs_the_packages_above_it_but_not_ones_own(graph: Graph) -> None:
    assert {"darwind.vision", "darwind.vision.observation"} <= graph["darwind.behaviour.head"]
    assert "darwind.robot.facts" in graph["darwind.robot.kinematics"]
    assert "darwind.sim" not in graph["darwind.sim.robot"]
    assert "darwind.sim.physics.backend" in graph["darwind.sim.build"]   # inside a function
    assert "darwind.sim.camera" in graph["darwind.sim.robot"]           # under TYPE_CHECKING
