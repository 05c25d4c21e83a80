"""docs/architecture.md against the code: every module it names exists (and every name it places in a module is
defined there), and every module of pantomon_core, pantomon_cli and pantomon_ros is named in it at least once.

The doc names modules in four ways, all read here: the package tables of pantomon_core (a row's package, e.g.
``io.bag``, and its bare module names), the overview's files (``signals.py``), paths in the pantomon_ros table and
the pantomon_cli section (``graph/client.py``, ``store_verb.py``, the verbs' modules), and dotted names anywhere
(``pantomon_core.method.decision``, ``method.decision.FirmVerdict``, ``graph.client.RigClient``, or relative to a
package, ``early.replay``). Read from the source files (no imports: the ROS modules need no rclpy here).
"""

from __future__ import annotations

import ast
import re
from functools import cache
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "architecture.md"
ROOTS = ("pantomon_core", "pantomon_cli", "pantomon_ros")
CODE = re.compile(r"`([^`\n]+)`")
DOTTED = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)+")
NOT_PYTHON = (".py", ".yaml", ".yml", ".toml", ".txt", ".sh", ".json", ".html", ".png", ".md", ".db", ".mcap", ".xml")


def _modules() -> dict[str, Path]:
    """Every module of the three packages (``pantomon_core.io.bag.reader``: its file), packages included."""
    found: dict[str, Path] = {}
    for root in ROOTS:
        for path in sorted((REPO / root).rglob("*.py")):
            rel = path.relative_to(REPO)
            if not all((REPO / Path(*rel.parts[:i]) / "__init__.py").is_file() for i in range(1, len(rel.parts))):
                continue  # launch/, libexec/: files, not modules of the package
            parts = list(rel.with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


MODULES = _modules()
PACKAGES = sorted({m for m, p in MODULES.items() if p.name == "__init__.py"}, key=len, reverse=True)


@cache
def _defined(module: str) -> frozenset[str]:
    """The names a module defines at its top level, read from its source; a package's also those it imports (what
    it exports): a name imported into a module is not placed there."""
    names: set[str] = set()
    for node in ast.parse(MODULES[module].read_text()).body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign | ast.AugAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, ast.Import | ast.ImportFrom) and MODULES[module].name == "__init__.py":
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return frozenset(names)


def _resolve(dotted: str) -> tuple[str | None, str, bool]:
    """A dotted name as the doc writes it: the module it names (the longest prefix that is one, the name taken as
    absolute or relative to any package), what is left of it (an attribute path), and whether it names a module
    for sure (more than a bare module name before the attribute: ``rest.window_s`` is the exciter's parameter);
    None with the reason when no module has that name."""
    parts = dotted.split(".")
    for base in ["", *PACKAGES]:
        for n in range(len(parts), 0, -1):
            module = ".".join(filter(None, [base, *parts[:n]]))
            if module in MODULES:
                return module, ".".join(parts[n:]), n > 1 or parts[0] in ROOTS or module in PACKAGES
    return None, "no such module", False


def _sections() -> dict[str, str]:
    """The doc's text by ``## `` heading (the part before the first one under ``""``)."""
    sections: dict[str, str] = {}
    name = ""
    for line in DOC.read_text().splitlines():
        if line.startswith("## "):
            name = line[3:].strip()
        sections[name] = sections.get(name, "") + line + "\n"
    return sections


def _named() -> tuple[dict[str, str], list[str]]:
    """What the doc names: each module with where it is named, and what it names that does not exist."""
    named: dict[str, str] = {}
    missing: list[str] = []

    def module(name: str, where: str) -> None:
        if name in MODULES:
            named.setdefault(name, where)
        else:
            missing.append(f"{where}: {name} is no module")

    sections = _sections()
    overview = sections[""]
    for file in re.findall(r"(?<![/\w])([a-z_]+)\.py\b", overview.split("```")[1]):
        module(f"pantomon_core.{file}", "the overview")
    for row in sections["pantomon_core"].splitlines():
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        if len(cells) < 3 or not cells[0].startswith("`"):
            continue
        package = f"pantomon_core.{cells[0].strip('`')}"
        module(package, f"the pantomon_core table's row {cells[0]}")
        for name in CODE.findall(cells[1]):
            if not name.endswith("/"):  # static/: the page's files
                module(f"{package}.{name}", f"the pantomon_core table's row {cells[0]}")
    for row in sections["pantomon_ros"].splitlines()[4:]:
        for path in CODE.findall(row.split("|")[1] if row.startswith("|") else ""):
            module("pantomon_ros." + path.removesuffix(".py").replace("/", "."), "the pantomon_ros table")
    cli = sections["pantomon_cli"]
    for path in re.findall(r"`([a-z_]+)\.py`", cli):
        module(f"pantomon_cli.{path}", "the pantomon_cli section")
    verbs = re.search(r"each verb is a module \(([^)]*)\)", cli.replace("\n", " "))
    assert verbs is not None, "the pantomon_cli section no longer lists the verbs' modules"
    for verb in CODE.findall(verbs.group(1)):
        module(f"pantomon_cli.{verb}", "the pantomon_cli section's verbs")
    for heading, text in sections.items():
        for code in CODE.findall(text):
            for dotted in DOTTED.findall(code):
                if dotted.endswith(NOT_PYTHON) or dotted.split(".")[0] not in {*ROOTS, *(m.split(".")[-1]
                                                                                         for m in MODULES)}:
                    continue  # not a module's name: FleetStore.history, metadata.yaml, options' values
                found, rest, sure = _resolve(dotted)
                where = f"section {heading or 'overview'!r}: `{dotted}`"
                if found is None:
                    if dotted.split(".")[0] in ROOTS or len(dotted.split(".")) > 2:
                        missing.append(f"{where}: {rest}")
                    continue
                if rest and rest.split(".")[0] not in _defined(found):
                    if sure:
                        missing.append(f"{where}: {found} defines no {rest.split('.')[0]}")
                    continue
                named.setdefault(found, where)
    return named, missing


def test_every_module_the_architecture_names_exists() -> None:
    _, missing = _named()
    assert missing == [], "docs/architecture.md names what the code does not have:\n" + "\n".join(missing)


def test_every_module_of_the_packages_is_in_the_architecture() -> None:
    named, _ = _named()
    modules = {m for m, p in MODULES.items() if p.name != "__init__.py" or m in ROOTS}
    absent = sorted(modules - set(named) - set(ROOTS))
    assert absent == [], "modules docs/architecture.md does not name: " + ", ".join(absent)
    assert len(named) > 100  # the doc was read: each of the three packages' modules found in it


def test_a_misplaced_name_is_found() -> None:
    """The check itself: a name placed in the wrong module, or a module that is not there, is refused."""
    assert _resolve("method.decision.FirmVerdict") == ("pantomon_core.method.decision", "FirmVerdict", True)
    assert "FirmVerdict" not in _defined("pantomon_core.method.early")
    assert _resolve("method.nowhere")[:2] == ("pantomon_core.method", "nowhere")
    assert "nowhere" not in _defined("pantomon_core.method")
    assert _resolve("nowhere.at_all")[0] is None
    assert _resolve("graph.client.RigClient") == ("pantomon_ros.graph.client", "RigClient", True)
    assert _resolve("rest.window_s") == ("pantomon_core.rig.rest", "window_s", False)
