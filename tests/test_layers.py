"""No import cycle among quadmanip's modules, imports inside functions included.

The graph is read from the sources with ``ast`` (nothing is imported): every ``import`` and
``from ... import`` anywhere in a module (top level, functions, ``if TYPE_CHECKING``) is an
edge to the module it names, relative imports resolved. A cycle is a strongly connected
component of more than one module (Tarjan). The layers themselves are checked by
``lint-imports`` (``[tool.importlinter]`` in pyproject.toml).
"""

from __future__ import annotations

import ast
from pathlib import Path

import quadmanip

PACKAGE_DIR = Path(quadmanip.__file__).parent


def _modules(package_dir: Path, package: str) -> dict[str, tuple[Path, bool]]:
    """Dotted name -> (source file, is a package) of every module under ``package_dir``."""
    modules = {}
    for path in sorted(package_dir.rglob("*.py")):
        parts = [package, *path.relative_to(package_dir).with_suffix("").parts]
        is_package = parts[-1] == "__init__"
        if is_package:
            parts.pop()
        modules[".".join(parts)] = (path, is_package)
    return modules


def import_graph(package_dir: Path, package: str) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (anywhere in its source)."""
    modules = _modules(package_dir, package)

    def owner(name: str) -> str | None:  # the module a dotted name lives in
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, (path, is_package) in modules.items():
        here = name.split(".") if is_package else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here[: len(here) - node.level + 1]
                    source = ".".join([*base, *([node.module] if node.module else [])])
                else:
                    source = node.module or ""
                # `from p import m` imports the module p.m when there is one, else a name of p
                targets = [
                    f"{source}.{alias.name}" if f"{source}.{alias.name}" in modules else source
                    for alias in node.names
                ]
            else:
                continue
            for target in targets:
                if target == package or target.startswith(package + "."):
                    imported = owner(target)
                    if imported is not None and imported != name:
                        graph[name].add(imported)
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (each sorted)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    for root in sorted(graph):  # iterative Tarjan: no recursion limit on long chains
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    cycles.append(sorted(component))
    return cycles


def _describe(cycles: list[list[str]], graph: dict[str, set[str]]) -> str:
    lines = []
    for members in cycles:
        lines.append("import cycle among: " + ", ".join(members))
        for module in members:
            inside = sorted(graph[module] & set(members))
            lines.append(f"    {module} imports {', '.join(inside)}")
    return "\n".join(lines)


def test_no_import_cycle_in_quadmanip():
    graph = import_graph(PACKAGE_DIR, "quadmanip")
    assert len(graph) > 50  # the walk found the package's modules
    cycles = import_cycles(graph)
    assert not cycles, _describe(cycles, graph)


def _write(root: Path, files: dict[str, str]) -> None:
    for relative, text in files.items():
        path = root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def test_a_cycle_through_a_function_level_import_is_found(tmp_path):
    _write(tmp_path / "pkg", {
        "__init__.py": "",
        "low.py": "def late():\n    from .sub.high import VALUE\n\n    return VALUE\n",
        "sub/__init__.py": "",
        "sub/high.py": "from ..low import late\n\nVALUE = 1\n",
        "sub/leaf.py": "import pkg.low\n",
        "alone.py": "import os\n",
    })  # fmt: skip
    graph = import_graph(tmp_path / "pkg", "pkg")
    assert graph["pkg.low"] == {"pkg.sub.high"}
    assert graph["pkg.sub.high"] == {"pkg.low"}
    assert graph["pkg.sub.leaf"] == {"pkg.low"}
    cycles = import_cycles(graph)
    assert cycles == [["pkg.low", "pkg.sub.high"]]
    message = _describe(cycles, graph)
    assert "pkg.low, pkg.sub.high" in message
    assert "pkg.sub.high imports pkg.low" in message


def test_a_cycle_through_the_package_and_a_longer_chain_are_found(tmp_path):
    _write(tmp_path / "pkg", {
        "__init__.py": "from .a import A\n\nNAME = 'pkg'\n",
        "a.py": "A = 1\n\n\ndef name():\n    from . import NAME\n\n    return NAME\n",
        "b.py": "from . import c\n",
        "c.py": "from .d import D\n",
        "d.py": "if True:\n    from .b import c as _c\nD = 0\n",
        "e.py": "from . import a, b\n",
    })  # fmt: skip
    graph = import_graph(tmp_path / "pkg", "pkg")
    assert graph["pkg.e"] == {"pkg.a", "pkg.b"}
    assert sorted(import_cycles(graph)) == [["pkg", "pkg.a"], ["pkg.b", "pkg.c", "pkg.d"]]


def test_an_acyclic_package_passes(tmp_path):
    _write(tmp_path / "pkg", {
        "__init__.py": "",
        "a.py": "from . import b\n",
        "b.py": "def f():\n    from .c import C\n\n    return C\n",
        "c.py": "C = 1\n",
    })  # fmt: skip
    assert import_cycles(import_graph(tmp_path / "pkg", "pkg")) == []


def test_the_scenario_accepts_exactly_the_registered_controller_variants():
    # the scenario lists the names itself (it imports no controller code)
    from quadmanip.controllers import VARIANT_NAMES
    from quadmanip.scenario import CONTROLLER_VARIANTS

    assert CONTROLLER_VARIANTS == VARIANT_NAMES
