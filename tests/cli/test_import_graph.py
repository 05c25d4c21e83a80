"""pantomon_cli's modules import each other without a circle, and none uses another's private ``_name``: what two
verbs share has a public home both import (:mod:`pantomon_cli.outcomes` for the output of judged bags)."""

from __future__ import annotations

import ast
from collections.abc import Mapping
from pathlib import Path

PACKAGE = "pantomon_cli"
CLI = Path(__file__).resolve().parents[2] / PACKAGE


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _dotted(node: ast.expr) -> str | None:
    """``a.b.c`` for the expression ``a.b.c``, else None."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute) and (base := _dotted(node.value)) is not None:
        return f"{base}.{node.attr}"
    return None


def _scan(name: str, source: str, modules: set[str]) -> tuple[set[str], list[str]]:
    """The package modules that module ``name`` imports (at the top, in a function or under TYPE_CHECKING, or by
    its dotted name in a string: ``importlib.import_module``, main's verb table), and each private name of another
    module it imports or reads through a module it imported."""
    is_package = any(m.startswith(f"{name}.") for m in modules)
    package = name if is_package else name.rpartition(".")[0]
    edges: set[str] = set()
    private: list[str] = []
    aliases: dict[str, str] = {}  # a local name bound to a package module
    tree = ast.parse(source, name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in modules:
                    edges.add(alias.name)
                    aliases[alias.asname or alias.name] = alias.name
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            for alias in node.names:
                submodule = f"{base}.{alias.name}"
                if submodule in modules:  # from pantomon_cli import analyse
                    edges.add(submodule)
                    aliases[alias.asname or alias.name] = submodule
                elif base in modules:  # from pantomon_cli.analyse import Job
                    edges.add(base)
                    if _is_private(alias.name):
                        private.append(f"{name} imports {base}.{alias.name}")
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in modules:
            edges.add(node.value)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _is_private(node.attr) and (dotted := _dotted(node.value)) is not None:
            module = aliases.get(dotted, dotted if dotted in modules else None)
            if module is not None and module != name:
                private.append(f"{name} uses {module}.{node.attr}")
    edges.discard(name)
    return edges, private


def _module_name(path: Path) -> str:
    parts = path.relative_to(CLI.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _sources() -> dict[str, str]:
    files = sorted(CLI.rglob("*.py"))
    assert len(files) >= 10
    return {_module_name(p): p.read_text(encoding="utf-8") for p in files}


def _graph(sources: Mapping[str, str]) -> tuple[dict[str, set[str]], list[str]]:
    modules = set(sources)
    graph: dict[str, set[str]] = {}
    private: list[str] = []
    for name, source in sources.items():
        graph[name], found = _scan(name, source, modules)
        private += found
    return graph, private


def _cycle(graph: Mapping[str, set[str]]) -> list[str] | None:
    """A circle of imports (its modules, the first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1: on the path being walked, 2: done
    path: list[str] = []

    def walk(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt):], nxt]
            if nxt not in state and (found := walk(nxt)) is not None:
                return found
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (found := walk(start)) is not None:
            return found
    return None


def test_the_scan_finds_circles_and_private_imports() -> None:
    sources = {
        "pantomon_cli": "",
        "pantomon_cli.a": "def f():\n    from pantomon_cli.b import _hidden\n",
        "pantomon_cli.b": "from pantomon_cli import c as other\nother._helper()\nother.__name__\n",
        "pantomon_cli.c": "import importlib\nimportlib.import_module('pantomon_cli.a')\n",
        "pantomon_cli.d": "from . import a\nfrom .b import public\nimport pantomon_cli.c\npantomon_cli.c._x\n",
    }
    graph, private = _graph(sources)
    assert graph == {"pantomon_cli": set(), "pantomon_cli.a": {"pantomon_cli.b"}, "pantomon_cli.b": {"pantomon_cli.c"},
                     "pantomon_cli.c": {"pantomon_cli.a"},
                     "pantomon_cli.d": {"pantomon_cli.a", "pantomon_cli.b", "pantomon_cli.c"}}
    assert sorted(private) == ["pantomon_cli.a imports pantomon_cli.b._hidden",
                               "pantomon_cli.b uses pantomon_cli.c._helper",
                               "pantomon_cli.d uses pantomon_cli.c._x"]
    assert _cycle(graph) == ["pantomon_cli.a", "pantomon_cli.b", "pantomon_cli.c", "pantomon_cli.a"]
    del graph["pantomon_cli.c"]
    assert _cycle(graph) is None


def test_the_package_imports_without_a_circle() -> None:
    graph, _ = _graph(_sources())
    # the scan sees the package's imports: the verb table, the verbs' shared modules, a lazy import
    assert {f"{PACKAGE}.analyse", f"{PACKAGE}.store_verb"} <= graph[f"{PACKAGE}.main"]
    assert f"{PACKAGE}.outcomes" in graph[f"{PACKAGE}.analyse"] & graph[f"{PACKAGE}.store"]
    assert f"{PACKAGE}.store" in graph[f"{PACKAGE}.analyse"]
    assert _cycle(graph) is None


def test_no_module_uses_another_modules_private_names() -> None:
    _, private = _graph(_sources())
    assert private == []
