"""Bad parameter files, refused by pantomon_core.model.params with one line (exit code 2 from ``pantomon
analyse``): a value out of range or not a number, an unknown parameter, invalid YAML. Rows of docs/bad-input.md's
table (tests/bad_input.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from bad_input import _fails, small_bag

__all__ = ["small_bag"]  # the fixtures of tests/bad_input.py, used here


# --- parameter files --------------------------------------------------------------------------------------

@pytest.mark.parametrize(("text", "words"), [("m_p: -1\n", "m_p (frame equivalent mass, kg) must be positive"),
                                             ("k_p: stiff\n", "must be a number"),
                                             ("m_q: 1\n", "unknown parameter(s) m_q"),
                                             ("m_p: [1\n", "is not valid yaml")])
def test_bad_parameter_file(tmp_path: Path, small_bag: Path, text: str, words: str) -> None:
    (tmp_path / "p.yaml").write_text(text)
    _fails(small_bag, words, extra=("--params", str(tmp_path / "p.yaml")))


def test_parameter_file_with_an_impossible_date(tmp_path: Path, small_bag: Path) -> None:
    (tmp_path / "p.yaml").write_text("m_p: 2001-02-30\n")
    _fails(small_bag, "is not valid yaml", extra=("--params", str(tmp_path / "p.yaml")))
