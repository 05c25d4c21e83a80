"""The packages' errors: re-raised at a boundary with their cause, and raised explicitly, never by an assert.

A ``from None`` would drop the cause that a developer reading a log or a debugger needs; the command line prints
only the error's message (pantomon_cli.main), so the chain costs the user nothing. An ``assert`` as a runtime check
vanishes under ``python -O`` and, where it holds, ends in a traceback instead of the package's one-line error.
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest
import yaml

from pantomon_cli.main import main
from pantomon_core.errors import AnalysisError, BaselineError, MessageError, ParameterError
from pantomon_core.io import messages
from pantomon_core.method.baseline import load_baseline
from pantomon_core.model.params import load_params
from pantomon_ros.parameters import Values

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("pantomon_core", "pantomon_cli", "pantomon_ros")


def _unchained(path: Path) -> list[int]:
    tree = ast.parse(path.read_text(), str(path))
    return [node.lineno for node in ast.walk(tree) if isinstance(node, ast.Raise)
            and isinstance(node.cause, ast.Constant) and node.cause.value is None]


def test_no_cause_is_dropped() -> None:
    sources = [path for package in PACKAGES for path in sorted((ROOT / package).rglob("*.py"))]
    assert len(sources) > 100
    dropped = {str(path.relative_to(ROOT)): lines for path in sources if (lines := _unchained(path))}
    assert not dropped, f"raise ... from None (the cause dropped): {dropped}"


def test_the_scan_finds_a_dropped_cause(tmp_path: Path) -> None:
    source = tmp_path / "m.py"
    source.write_text("try:\n    int('x')\nexcept ValueError:\n    raise KeyError('k') from None\n")
    assert _unchained(source) == [4]


def _asserts(path: Path) -> list[int]:
    return [node.lineno for node in ast.walk(ast.parse(path.read_text(), str(path))) if isinstance(node, ast.Assert)]


def test_no_assert_is_a_runtime_check() -> None:
    sources = [path for package in PACKAGES for path in sorted((ROOT / package).rglob("*.py"))]
    found = {str(path.relative_to(ROOT)): lines for path in sources if (lines := _asserts(path))}
    assert not found, f"assert used as a runtime check (raise the package's error instead): {found}"


def test_the_scan_finds_an_assert(tmp_path: Path) -> None:
    source = tmp_path / "m.py"
    source.write_text("x = 1\nassert x is not None\n")
    assert _asserts(source) == [2]


def test_a_node_parameter_of_another_type_is_refused_with_its_name() -> None:
    values = Values({"rate_hz": "fast", "count": 2.5, "topics": "a", "gains": [1, 2.5]})
    with pytest.raises(ParameterError, match="parameter rate_hz: expected a number, got 'fast'"):
        values.number("rate_hz")
    with pytest.raises(ParameterError, match="parameter count: expected an integer, got 2.5"):
        values.integer("count")
    with pytest.raises(ParameterError, match="parameter topics: expected a list of strings"):
        values.texts("topics")
    assert values.numbers("gains") == [1.0, 2.5]


def test_a_segmenter_with_no_test_under_way_refuses_to_cut() -> None:
    from pantomon_core.live.segmenter import Segmenter

    with pytest.raises(AnalysisError, match="no test is under way"):
        Segmenter().under_way()


def test_a_parameter_file_refused_keeps_the_parser_error(tmp_path: Path) -> None:
    (tmp_path / "p.yaml").write_text("m_p: [1\n")
    with pytest.raises(ParameterError, match="is not valid yaml") as caught:
        load_params(tmp_path / "p.yaml")
    assert isinstance(caught.value.__cause__, yaml.YAMLError)


def test_a_corrupt_baseline_keeps_the_message_error(tmp_path: Path) -> None:
    (tmp_path / "b.json").write_text("{not json")
    with pytest.raises(BaselineError, match="is corrupt") as caught:
        load_baseline(tmp_path / "b.json")
    assert isinstance(caught.value.__cause__, MessageError)
    assert isinstance(caught.value.__cause__.__cause__, json.JSONDecodeError)


def test_a_message_that_is_not_json_keeps_the_decoder_error() -> None:
    with pytest.raises(MessageError, match="is not JSON") as caught:
        messages.decode("verdict", "{")
    assert isinstance(caught.value.__cause__, json.JSONDecodeError)


def test_the_command_line_prints_the_message_not_the_chain(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "p.yaml").write_text("m_p: [1\n")
    code = main(["analyse", str(ROOT / "bags" / "dashpot_leak_90"), "--params", str(tmp_path / "p.yaml")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1, err
    assert err.startswith("pantomon analyse: error: --params: parameter file") and "is not valid yaml" in err
    assert "Traceback" not in err and "direct cause" not in err and "YAMLError" not in err
