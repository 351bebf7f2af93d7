"""The package's import graph, read from the source with ``ast`` (imports inside functions and
relative imports included, nothing is imported): no cycle between modules, no import from a
lower layer to a higher one, nobody inside the package imports from the package root, and the
version is written once.

The layers, low to high (a module may import from its own layer or lower ones):

==  =====================================================================================
0   ``_version``, ``errors``
1   ``_validation``, ``io/``
2   ``models/``, ``robot``, ``reference``, ``gains``
3   ``trajectories/``
4   ``parts/`` (sensors, observers, controllers, actuators, plants, registry, build)
5   ``simulation/`` (the closed loop, the batch engine, the executors of many runs)
6   ``analysis/``
7   ``plotting``, ``viz/``, ``experiment/``
8   applications: ``online/``, ``study/``, ``compare/``, ``drive/``, ``bench/``, ``identify/``
9   ``cli/``, ``__main__`` and the package root ``armtrack/__init__.py``
==  =====================================================================================

Run as a script (``python tests/test_structure.py [src/armtrack]``) it prints the graph's size,
its cycles and its upward imports.
"""

from __future__ import annotations

import ast
import re
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "src" / "armtrack"

#: the first name below ``armtrack`` → its layer (the package root itself is the top layer)
LAYERS: dict[str, int] = {
    "_version": 0,
    "errors": 0,
    "_validation": 1,
    "io": 1,
    "models": 2,
    "robot": 2,
    "reference": 2,
    "gains": 2,
    "trajectories": 3,
    "parts": 4,
    "simulation": 5,
    "analysis": 6,
    "plotting": 7,
    "viz": 7,
    "experiment": 7,
    "online": 8,
    "study": 8,
    "compare": 8,
    "drive": 8,
    "bench": 8,
    "identify": 8,
    "cli": 9,
    "__main__": 9,
}
TOP = 9

#: module → imported module → the line numbers of its imports
Graph = dict[str, dict[str, list[int]]]


def modules(package: Path) -> dict[str, Path]:
    """Every module of ``package`` by dotted name (a package by the name of its folder)."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _imports(name: str, path: Path, known: Mapping[str, Path]) -> Iterator[tuple[str, int, str | None]]:
    """``(imported module, line, name taken from it)`` of every import of the package anywhere in
    the file (top level, functions, classes, ``if`` blocks); ``from pkg import sub`` counts as an
    import of the module ``pkg.sub`` when there is one, else of ``pkg``."""
    root = name.split(".")[0]
    here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == root:
                    yield alias.name, node.lineno, None
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - node.level + 1]
                source = ".".join([*base, *([node.module] if node.module else [])])
            else:
                source = node.module or ""
            if source.split(".")[0] != root:
                continue
            for alias in node.names:
                sub = f"{source}.{alias.name}"
                yield (sub if sub in known else source), node.lineno, alias.name


def import_graph(package: Path = PACKAGE) -> Graph:
    """The module graph of ``package``: an edge for every import of one of its modules."""
    known = modules(package)
    graph: Graph = {name: {} for name in known}
    for name, path in known.items():
        for target, line, _ in _imports(name, path, known):
            while target not in known and "." in target:  # a name inside a module: the module
                target = target.rsplit(".", 1)[0]
            if target != name:
                graph[name].setdefault(target, []).append(line)
    return graph


def cycles(graph: Graph) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(graph[start]))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, edges = work[-1]
            w = next(edges, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(graph.get(w, ()))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                component = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    component.append(w)
                    if w == v:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def layer(module: str, layers: Mapping[str, int] = LAYERS) -> int | None:
    """The layer of ``module`` by its first name below the root (None: not in the table)."""
    parts = module.split(".")
    return TOP if len(parts) == 1 else layers.get(parts[1])


def upward(graph: Graph, layers: Mapping[str, int] = LAYERS) -> list[str]:
    """The imports that run from a lower layer to a higher one, as ``a (0) -> b (9), line n``."""
    out = []
    for a, targets in graph.items():
        for b, lines in targets.items():
            la, lb = layer(a, layers), layer(b, layers)
            if la is not None and lb is not None and lb > la:
                out.append(f"{a} ({la}) -> {b} ({lb}), line {', '.join(map(str, lines))}")
    return sorted(out)


def root_imports(package: Path = PACKAGE) -> list[str]:
    """Imports from the package root by any module but the root itself: ``import armtrack``,
    ``from armtrack import …`` (even of a submodule: name the module's own path instead) and
    ``armtrack.__version__``."""
    root = package.name
    out = []
    for name, path in modules(package).items():
        if name == root:
            continue
        here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.ImportFrom):
                base = here[: len(here) - node.level + 1] if node.level else []
                source = ".".join([*base, *([node.module] if node.module else [])])
                if source == root:
                    out.append(
                        f"{name}, line {node.lineno}: from {root} import {', '.join(a.name for a in node.names)}"
                    )
            elif isinstance(node, ast.Import) and any(a.name == root for a in node.names):
                out.append(f"{name}, line {node.lineno}: import {root}")
            elif isinstance(node, ast.Attribute) and node.attr == "__version__" and _names(node.value) == root:
                out.append(f"{name}, line {node.lineno}: {root}.__version__")
    return sorted(out)


def _names(node: ast.expr) -> str | None:
    """``a.b.c`` of an attribute chain of names, else None."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        inner = _names(node.value)
        return None if inner is None else f"{inner}.{node.attr}"
    return None


def summary(package: Path = PACKAGE, layers: Mapping[str, int] = LAYERS) -> dict[str, int]:
    """The numbers of the graph: modules, imports (edges), cycles, upward imports, root imports."""
    graph = import_graph(package)
    return {
        "modules": len(graph),
        "edges": sum(len(t) for t in graph.values()),
        "cycles": len(cycles(graph)),
        "upward": len(upward(graph, layers)),
        "root_imports": len(root_imports(package)),
    }


# ---------------------------------------------------------------------- the reader, on known input
def _write(package: Path, files: Mapping[str, str]) -> None:
    for rel, text in files.items():
        path = package / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def test_the_reader_sees_imports_in_functions_relative_imports_and_the_root(tmp_path: Path) -> None:
    package = tmp_path / "armtrack"
    _write(
        package,
        {
            "__init__.py": "from armtrack.robot import Robot\n",
            "errors.py": "def f():\n    from armtrack.parts import x\n",  # 0 -> 4 inside a function
            "robot.py": "from .errors import E\n",  # relative
            "parts/__init__.py": "",
            "parts/x.py": "class A:\n    def m(self):\n        from ..robot import Robot\n",
            "parts/y.py": "from armtrack import __version__\nfrom armtrack.parts import x\n",
            "cli.py": "import armtrack.parts.y as y\n",
        },
    )
    graph = import_graph(package)
    assert graph["armtrack"] == {"armtrack.robot": [1]}
    assert graph["armtrack.errors"] == {"armtrack.parts.x": [2]}
    assert graph["armtrack.robot"] == {"armtrack.errors": [1]}
    assert graph["armtrack.parts.x"] == {"armtrack.robot": [3]}
    assert graph["armtrack.parts.y"] == {"armtrack": [1], "armtrack.parts.x": [2]}
    assert graph["armtrack.cli"] == {"armtrack.parts.y": [1]}
    assert cycles(graph) == [["armtrack.errors", "armtrack.parts.x", "armtrack.robot"]]
    assert upward(graph) == [
        "armtrack.errors (0) -> armtrack.parts.x (4), line 2",
        "armtrack.parts.y (4) -> armtrack (9), line 1",
    ]
    assert root_imports(package) == ["armtrack.parts.y, line 1: from armtrack import __version__"]


def test_tarjan_on_a_graph_of_two_cycles_and_a_chain() -> None:
    graph: Graph = {"a": {"b": [1]}, "b": {"a": [1], "c": [1]}, "c": {"d": [1]}, "d": {"e": [1]}, "e": {"c": [1]}}
    graph["f"] = {"a": [1]}
    assert sorted(cycles(graph)) == [["a", "b"], ["c", "d", "e"]]
    assert cycles({"a": {"b": [1]}, "b": {"c": [1]}, "c": {}}) == []


# ---------------------------------------------------------------------- the package
def test_every_module_has_a_layer() -> None:
    missing = sorted(m for m in modules(PACKAGE) if layer(m) is None)
    assert not missing, f"give these modules a layer in LAYERS (and a place in docs/architecture.md): {missing}"


def test_no_import_cycle() -> None:
    graph = import_graph()
    found = cycles(graph)
    edges = [f"{a} -> {b}, line {graph[a][b]}" for c in found for a in c for b in graph[a] if b in c]
    assert not found, "import cycles (modules that import each other, directly or not):\n" + "\n".join(edges)


def test_no_import_from_a_lower_layer_to_a_higher_one() -> None:
    found = upward(import_graph())
    assert not found, "imports from a lower layer to a higher one (move the code down, or the import):\n" + "\n".join(
        found
    )


def test_nobody_imports_the_package_root() -> None:
    found = root_imports()
    assert not found, "import from the package root (use armtrack._version or the module itself):\n" + "\n".join(found)


#: the module paths before the tree followed the data flow (see CHANGELOG.md): none is left behind
OLD_PATHS = (
    "observers", "controllers", "plants", "batch", "sensing.py", "actuators.py", "components.py",
    "registry.py", "chart.py", "gain_ops.py", "formats.py", "provenance.py", "_checks.py", "_args.py",
    "_outputs.py", "_progress.py", "bench.py", "bench_compiled.py", "study/tables.py",
    "study/executors.py", "analysis/_args.py",
)  # fmt: skip


def test_no_module_is_left_at_an_old_path() -> None:
    left = [old for old in OLD_PATHS if (PACKAGE / old).exists()]
    assert not left, f"modules left at their old paths (move them, no aliases): {left}"


def test_the_version_is_written_once() -> None:
    """``_version.py`` holds the one version; pyproject.toml reads it from there."""
    pattern = re.compile(r"""^__version__\s*=\s*["']([^"']+)["']""", re.MULTILINE)
    defined = {p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*.py") if pattern.search(p.read_text())}
    assert defined == {"_version.py"}
    pyproject = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    assert re.search(r'^dynamic\s*=\s*\["version"\]', pyproject, re.MULTILINE)
    assert not re.search(r"^version\s*=", pyproject, re.MULTILINE), "pyproject.toml must not write a version"
    assert 'metadata.version.input = "src/armtrack/_version.py"' in pyproject
    citation = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    (version,) = pattern.findall((PACKAGE / "_version.py").read_text(encoding="utf-8"))
    assert re.search(rf"^version: {re.escape(version)}$", citation, re.MULTILINE), "CITATION.cff: the same version"


def test_the_installed_version_is_the_one_written() -> None:
    from importlib.metadata import version

    import armtrack
    from armtrack._version import __version__

    text = (PACKAGE / "_version.py").read_text(encoding="utf-8")
    assert f'__version__ = "{__version__}"' in text
    assert armtrack.__version__ == __version__
    assert version("armtrack") == __version__


if __name__ == "__main__":  # pragma: no cover - a report, not a test
    package = Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else PACKAGE
    print(summary(package))
    graph = import_graph(package)
    for component in cycles(graph):
        print("cycle:", " <-> ".join(component))
    for edge in upward(graph):
        print("upward:", edge)
    for edge in root_imports(package):
        print("root:", edge)
