"""No traceback from any command line: every verb with a malformed value of each of its options, the options and
their kinds taken from the parser itself (so an option added later is tested too). Each malformed value is refused
with exit code 2 and one line on stderr naming the option, or is one of the documented successes below
(docs/bad-input.md, "The command line"); a store's password is never printed. The values by kind: paths that are
missing, directories, unwritable or of the wrong extension; numbers that are NaN, infinite, not numbers or far
out of range; empty strings; store addresses that are malformed or unreachable.

``record`` and ``demo`` run up to the point where they would start ROS 2 (their recorder, their rig): an option
they accept is a documented success there.
"""

from __future__ import annotations

import argparse
import functools
import os
import stat
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pantomon_cli.main import VERBS, build_parser, main

SECRET = "s3cret-Pw"


class Accepted(Exception):
    """Raised where record and demo would start ROS 2: the command line was accepted."""


@contextmanager
def unwritable(directory: Path) -> Iterator[Path]:
    """``directory`` made unwritable to this process (root: immutable, as a read-only mount is)."""
    directory.mkdir(parents=True, exist_ok=True)
    if os.geteuid() == 0:
        subprocess.run(["chattr", "+i", str(directory)], check=True, capture_output=True)
        try:
            yield directory
        finally:
            subprocess.run(["chattr", "-i", str(directory)], check=True, capture_output=True)
    else:
        directory.chmod(stat.S_IRUSR | stat.S_IXUSR)
        try:
            yield directory
        finally:
            directory.chmod(stat.S_IRWXU)


@dataclass
class Places:
    """The paths the malformed values point at."""

    root: Path
    bag: Path
    store: Path
    unwritable: Path
    n: int = 0

    def new(self, suffix: str = "") -> str:
        self.n += 1
        return str(self.root / "new" / f"out{self.n}{suffix}")

    @property
    def missing(self) -> str:
        return str(self.root / "no" / "such" / "thing")

    @property
    def directory(self) -> str:
        return str(self.root / "a_directory")

    @property
    def text_file(self) -> str:
        return str(self.root / "notes.txt")


@pytest.fixture(scope="module")
def places(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Places]:
    root = tmp_path_factory.mktemp("cli_options")
    (root / "new").mkdir()
    (root / "a_directory").mkdir()
    (root / "notes.txt").write_text("not a bag, not a store, not a parameter file: \x00\x01\n")
    bag = root / "px1.bag"
    assert main(["simulate", "--out", str(bag), "--duration", "12", "--rate", "200", "--unit-id", "PX-1",
                 "--noise", "0.01", "--seed", "3"]) == 0
    store = root / "fleet.db"
    assert main(["analyse", str(bag), "--db", str(store)]) == 0
    with unwritable(root / "locked") as locked:
        yield Places(root, bag, store, locked)


def base_command(verb: str, p: Places) -> list[str]:
    """A valid, quick command of the verb, to which one malformed value is added."""
    return {
        "modal": ["modal"],
        "simulate": ["simulate", "--out", p.new(".bag"), "--duration", "4", "--rate", "100"],
        "analyse": ["analyse", str(p.bag)],
        "baseline": ["baseline", "--from-model", "--out", p.new(".json")],
        "report": ["report", str(p.bag), "--out", p.new(".html")],
        "history": ["history", "PX-1", "--db", str(p.store)],
        "record": ["record", "--duration", "1", "--out", p.new()],
        "demo": ["demo", "--out", p.new()],
        "store check": ["store", "check", "--db", str(p.store)],
        "store migrate": ["store", "migrate", "--db", str(p.store)],
    }[verb]


@functools.cache
def verb_parsers() -> list[tuple[str, argparse.ArgumentParser]]:
    """Every verb's parser (the store's two steps each), as the command line builds them."""
    out = []
    for verb in VERBS:
        parser = build_parser([verb])
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        verb_parser = sub.choices[verb]
        steps = [a for a in verb_parser._actions if isinstance(a, argparse._SubParsersAction)]
        if steps:
            out += [(f"{verb} {step}", p) for step, p in steps[0].choices.items()]
        else:
            out.append((verb, verb_parser))
    return out


def malformed(action: argparse.Action, p: Places) -> list[tuple[str, str]]:
    """(kind, value) of the malformed values for the action's type."""
    kind = getattr(action.type, "__name__", "str") if action.type is not None else "str"
    if action.choices is not None:
        return [("not a choice", "bogus"), ("empty", "")]
    suffix = ".png" if "PNG" in str(action.metavar) else ".html" if "HTML" in str(action.metavar) else ".json"
    return {
        "number": [("nan", "nan"), ("inf", "inf"), ("-inf", "-inf"), ("empty", ""), ("not a number", "abc"),
                   ("overflow", "1e999"), ("huge", "1e12"), ("huge negative", "-1e12")],
        "integer": [("nan", "nan"), ("empty", ""), ("not a number", "abc"), ("fraction", "1.5"),
                    ("huge", str(10 ** 30)), ("negative", "-1")],
        "input_file": [("missing", p.missing), ("directory", p.directory), ("empty", ""),
                       ("wrong kind", p.text_file)],
        "output file": [("missing directory", p.missing + suffix), ("directory", p.directory), ("empty", ""),
                        ("wrong extension", p.new(".txt")), ("unwritable", str(p.unwritable / f"x{suffix}"))],
        "output directory": [("empty", ""), ("a file", p.text_file), ("unwritable", str(p.unwritable / "x")),
                             ("missing parent", p.missing)],
        "db_location": [("empty", ""), ("directory", p.directory), ("malformed URL", "postgresql://[bad"),
                        ("unreachable", f"postgresql://pantomon:{SECRET}@/db?host={p.missing}"),
                        ("password in the query", f"postgresql://pantomon@/db?host={p.missing}&password={SECRET}"),
                        ("keyword/value", f"host={p.missing} dbname=fleet password='{SECRET}'"),
                        ("missing", p.new(".db")), ("missing directory", p.missing + ".db"),
                        ("not a store", p.text_file),
                        ("unwritable", str(p.unwritable / "fleet.db"))],
        "topic_name": [("empty", ""), ("two words", "two words"), ("digit first", "/9bad"), ("double slash", "//x")],
        "unit_id": [("empty", ""), ("two words", "two words"), ("too long", "x" * 65), ("SQL", "PX-1';DROP")],
        "fault_spec": [("empty", ""), ("no severity", "dashpot_leak"), ("unknown", "bogus=0.5"),
                       ("nan", "dashpot_leak=nan"), ("out of range", "dashpot_leak=2")],
        "bag_argument": [("empty", ""), ("missing", p.missing), ("directory without bags", p.directory),
                         ("not a bag", p.text_file)],
        "non_empty": [("empty", ""), ("blank", "   ")],
        "mount": [("empty", ""), ("blank", "   "), ("not an axis", "+w"), ("nan angle", "rpy:nan,0,0"),
                  ("zero quaternion", "quat:0,0,0,0"), ("too few angles", "rpy:0.1")],
        "str": [("empty", ""), ("blank", "   "), ("two words", "two words"), ("nan", "a=nan"), ("long", "x" * 300)],
        "head_offset": [("nan", "nan"), ("empty", ""), ("not a number", "abc"), ("out of range", "5")],
    }[kind]


DOCUMENTED_SUCCESS = {
    # (verb, option, kind): why it is done, as docs/bad-input.md states it
    ("analyse", "--db", "missing"): "a missing store file is created",
    ("analyse", "--jobs", "huge"): "at most one worker per bag",
    ("report", "--jobs", "huge"): "at most one worker per bag",
    ("analyse", "--min-history", "huge"): "no unit has that many healthy tests: judged against the fleet",
    ("report", "--min-history", "huge"): "no unit has that many healthy tests: judged against the fleet",
    ("history", "--min-history", "huge"): "no unit has that many healthy tests: judged against the fleet",
    ("simulate", "--seed", "huge"): "any non-negative integer seeds the noise",
    ("simulate", "--variation-seed", "huge"): "any non-negative integer seeds the variation",
    ("simulate", "--bias", "huge"): "a bias beyond the range saturates the readings",
    ("simulate", "--bias", "huge negative"): "a bias beyond the range saturates the readings",
    ("simulate", "--noise", "huge"): "noise beyond the range saturates the readings",
    ("simulate", "--range-g", "huge"): "any range above 0",
    ("simulate", "--resolution", "huge"): "a resolution coarser than the range reads a constant",
    ("baseline", "--unit-spread", "huge"): "any spread >= 0 (the verdicts then see only gross faults)",
    ("baseline", "--mass-spread", "huge"): "any spread >= 0 (the verdicts then see only gross faults)",
    ("baseline", "--prior-strength", "overflow"): "1e999 is inf: the model's tolerance taken as known",
    ("record", "--linger", "huge"): "a test's bag waits for its final verdict until the recorder stops",
    ("record", "--duration", "huge"): "it records until Ctrl-C or SIGTERM",
    ("report", "--title", "two words"): "any title",
    ("baseline", "--prior-strength", "inf"): "inf: the model's tolerance taken as known",
    ("baseline", "--prior-strength", "huge"): "the tolerance counts as that many recordings",
    ("baseline", "--prior-mean-strength", "huge"): "the model's mean counts as that many recordings",
    ("demo", "--out", "missing parent"): "the output directory is created with its parents",
    ("record", "--out", "missing parent"): "the output directory is created with its parents",
}


def cases() -> list[tuple[str, str, str, str]]:
    out = []
    p = Places(Path("/x"), Path("/x"), Path("/x"), Path("/x"))  # kinds and values' shapes only
    for verb, parser in verb_parsers():
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction) or action.nargs == 0:
                continue
            name = action.option_strings[0] if action.option_strings else action.dest
            for kind, _ in malformed(action, p):
                out.append((verb, name, kind, f"{verb} {name} {kind}"))
    return out


def _find(verb: str, name: str) -> argparse.Action:
    parser = dict(verb_parsers())[verb]
    return next(a for a in parser._actions if (a.option_strings and a.option_strings[0] == name) or a.dest == name)


@pytest.mark.parametrize(("verb", "name", "kind"), [c[:3] for c in cases()], ids=[c[3] for c in cases()])
def test_a_malformed_value_is_refused_in_one_line_naming_the_option(
        verb: str, name: str, kind: str, places: Places, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    action = _find(verb, name)
    value = dict(malformed(action, places))[kind]
    argv = base_command(verb, places)
    if not action.option_strings:  # a positional: replaces the base command's
        if verb == "history":
            argv[1] = value
        elif verb == "baseline":
            argv = ["baseline", "--out", places.new(".json"), value]
        else:
            argv[1] = value
    elif action.nargs == 3:
        argv += [name, value, "0", "0"]
    else:
        argv.append(f"{name}={value}")
    if verb in ("record", "demo"):
        def accepted(*_a: object, **_k: object) -> None:
            raise Accepted

        import pantomon_core.io.recorder
        import pantomon_ros.graph.processes

        monkeypatch.setattr(pantomon_core.io.recorder, "Recorder", accepted)
        monkeypatch.setattr(pantomon_ros.graph.processes, "Rig", accepted)
        monkeypatch.setattr(os, "environ", dict(os.environ))  # record sets its DDS profile in the environment
    capsys.readouterr()
    try:
        code = main(argv)
    except Accepted:
        code = 0
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    assert SECRET not in out + err, out + err
    if (verb, name, kind) in DOCUMENTED_SUCCESS:
        assert code == 0, (argv, err)
        return
    assert code == 2, (argv, code, out, err)
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    prefix = f"pantomon {verb.split()[0]}"
    assert lines[0].startswith(prefix), lines[0]
    named = name if action.option_strings else str(action.metavar)
    assert named in lines[0] or (value.strip() and value in lines[0]), lines[0]


def test_every_verb_and_option_is_covered() -> None:
    """The generated cases reach every verb and every option that takes a value (a verb or option added later
    without a kind of malformed values fails here, in ``malformed``)."""
    covered = {(c[0], c[1]) for c in cases()}
    assert {v for v, _ in covered} == {v for v, _ in verb_parsers()}
    assert ("simulate", "--rate") in covered and ("history", "--db") in covered and ("analyse", "bags") in covered
    assert len(covered) > 60
    assert {k for (_, _, k) in DOCUMENTED_SUCCESS} <= {c[2] for c in cases()}


def _number_options() -> list[tuple[str, str, argparse.Action]]:
    return [(verb, a.option_strings[0], a) for verb, parser in verb_parsers() for a in parser._actions
            if a.option_strings and getattr(a.type, "__name__", "") in ("number", "integer")]


numbers_as_typed = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats().map(lambda x: f"{x:.3e}"),
    st.integers(min_value=-10**20, max_value=10**20).map(str),
    st.text(st.characters(codec="ascii"), max_size=12),
    st.sampled_from(["nan", "-nan", "+inf", "Infinity", "1_000", "0x10", " 5 ", "1e-400", "-0", "٣"]))


@settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(text=numbers_as_typed, which=st.integers(min_value=0))
def test_any_text_for_a_number_is_a_finite_number_or_refused_with_the_rule(text: str, which: int) -> None:
    """Each number option of every verb, with any text: its type gives a finite number (an integer for an integer
    option) or refuses it with ``argparse.ArgumentTypeError`` (argparse's one line naming the option), never
    anything else."""
    options = _number_options()
    verb, name, action = options[which % len(options)]
    assert action.type is not None
    try:
        value = action.type(text)
    except argparse.ArgumentTypeError as exc:
        assert str(exc) and "\n" not in str(exc), (verb, name, text)
        return
    assert isinstance(value, (int, float)) and value == value, (verb, name, text, value)
    assert abs(value) != float("inf") or (verb, name) == ("baseline", "--prior-strength"), (verb, name, text)
    if getattr(action.type, "__name__", "") == "integer":
        assert isinstance(value, int), (verb, name, text, value)


def test_the_number_options_are_found() -> None:
    names = {(v, n) for v, n, _ in _number_options()}
    assert {("simulate", "--rate"), ("simulate", "--seed"), ("analyse", "--jobs"), ("demo", "--domain-id"),
            ("baseline", "--false-alarm-rate"), ("record", "--linger")} <= names
