"""One home for the array aliases: ``pantomon_core.typing`` (issue 25: 28 modules had defined their own)."""

from __future__ import annotations

import ast
from pathlib import Path

from pantomon_core import typing as core_typing

ROOT = Path(__file__).resolve().parents[2]
ALIASES = set(core_typing.__all__)


def _module_level_aliases(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    names = set()
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(
            node, ast.AnnAssign) else []
        names |= {target.id for target in targets if isinstance(target, ast.Name)} & ALIASES
    return names


def test_no_module_defines_its_own_array_alias() -> None:
    sources = [path for package in ("pantomon_core", "pantomon_cli", "pantomon_ros", "bench")
               for path in sorted((ROOT / package).rglob("*.py")) if path != ROOT / "pantomon_core" / "typing.py"]
    assert len(sources) > 100
    defining = {str(path.relative_to(ROOT)): names for path in sources if (names := _module_level_aliases(path))}
    assert not defining, f"define their own array alias instead of importing pantomon_core.typing's: {defining}"


def test_the_aliases_are_found() -> None:
    assert _module_level_aliases(ROOT / "pantomon_core" / "typing.py") == ALIASES == {"FloatArray", "IntArray",
                                                                                       "ByteArray"}
