"""What the command line prints besides its results: a closed stdout ends every verb quietly (exit code 141, as a
shell reports SIGPIPE, nothing on stderr); long work over many bags shows its progress and states its expected
duration, on a terminal as a bar and otherwise as a line every few seconds; ``pantomon demo --help`` and
docs/usage.md list the same exit codes, the ones the demo returns."""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pantomon_cli import bags as bags_module
from pantomon_cli.bags import Progress
from pantomon_cli.main import main
from pantomon_core.errors import EXIT_BROKEN_PIPE, EXIT_ERROR, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bag_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("output_bags")
    for i in range(3):
        assert main(["simulate", "--out", str(d / f"b{i}"), "--duration", "12", "--rate", "200", "--noise", "0.01",
                     "--seed", str(i), "--unit-id", "PX-1", "--test-id", f"t{i}",
                     "--start", f"2026-03-0{i + 1}T08:00:00Z"]) == 0
    assert main(["analyse", str(d), "--db", str(d.parent / "fleet.db")]) == 0
    return d


def _closed_stdout(argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """``pantomon ARGV`` with its stdout a pipe whose reader has gone (``| head -0``)."""
    read, write = os.pipe()
    os.close(read)
    try:
        env = dict(os.environ, AMENT_PREFIX_PATH=str(Path(sys.executable).parent.parent))
        return subprocess.run([sys.executable, "-m", "pantomon_cli.main", *argv], stdout=write,
                              stderr=subprocess.PIPE, text=True, timeout=120, cwd=cwd, env=env, check=False)
    finally:
        os.close(write)


@pytest.mark.parametrize("verb", ["--help", "--version", "modal", "simulate", "analyse", "baseline", "report",
                                  "history", "store check", "store migrate", "record", "demo"])
def test_a_closed_stdout_ends_every_verb_quietly(verb: str, bag_dir: Path, tmp_path: Path) -> None:
    db = str(bag_dir.parent / "fleet.db")
    argv = {"--help": ["--help"], "--version": ["--version"], "modal": ["modal"],
            "simulate": ["simulate", "--out", str(tmp_path / "s.bag"), "--duration", "3", "--rate", "100"],
            "analyse": ["analyse", str(bag_dir / "b0")], "baseline": ["baseline", "--from-model", "--out",
                                                                       str(tmp_path / "b.json")],
            "report": ["report", str(bag_dir / "b0"), "--out", str(tmp_path / "r.html")],
            "history": ["history", "PX-1", "--db", db], "store check": ["store", "check", "--db", db],
            "store migrate": ["store", "migrate", "--db", db],
            "record": ["record", "--duration", "0.5", "--out", str(tmp_path / "rec")],
            "demo": ["demo", "--out", str(tmp_path / "demo")]}[verb]
    proc = _closed_stdout(argv, tmp_path)
    assert proc.returncode == EXIT_BROKEN_PIPE, proc.stderr
    assert proc.stderr == ""


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_progress_bar_on_a_terminal_states_the_time_left() -> None:
    stream = Terminal()
    p = Progress(4, stream, "pantomon analyse", workers=2, seconds_per_bag=1.0)
    assert p.expected_s() == pytest.approx(2.0)  # 4 bags, 2 at a time, 1 s each
    p.draw()
    time.sleep(0.05)
    p.advance()
    p.close()
    text = stream.getvalue()
    assert "\r[" + "." * 30 + "] 0/4 bags, 0 s elapsed, ~2 s left" in text
    assert re.search(r"\r\[#{8}\.{22}\] 1/4 bags, 0 s elapsed, ~0 s left", text), text
    assert text.endswith("\r\033[K")


def test_without_a_terminal_a_line_every_few_seconds(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(bags_module, "LINE_EVERY_S", 0.1)
    stream = io.StringIO()
    now = [100.0]  # the work's own clock, s: its figures do not depend on how busy the machine is
    p = Progress(3, stream, "pantomon report", "judged and drawn", workers=1, seconds_per_bag=1.5,
                 clock=lambda: now[0])
    time.sleep(0.25)  # lines at 0 s elapsed
    now[0] += 0.25
    p.advance()  # one bag in 0.25 s: three in 0.75 s, 0.5 s left
    time.sleep(0.25)
    p.close()
    lines = stream.getvalue().splitlines()
    assert lines[0] == "pantomon report: 3 bags to be judged and drawn, 1 at a time; expected to take about 4 s"
    assert "pantomon report: 0/3 bags judged and drawn, 0 s elapsed, about 4 s left" in lines
    later = [line for line in lines if line.startswith("pantomon report: 1/3")]
    assert later and re.fullmatch(r"pantomon report: 1/3 bags judged and drawn, 0 s elapsed, about 1 s left",
                                  later[-1]), lines
    n = len(lines)
    time.sleep(0.3)
    assert len(stream.getvalue().splitlines()) == n  # closed: no more lines
    quiet = io.StringIO()
    Progress(2, quiet, seconds_per_bag=0.5).close()  # short work: not announced
    assert quiet.getvalue() == ""


def test_report_of_many_bags_says_how_long_it_takes(monkeypatch: pytest.MonkeyPatch, bag_dir: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(bags_module, "LINE_EVERY_S", 0.2)
    capsys.readouterr()
    assert main(["report", str(bag_dir), "--out", str(tmp_path / "r.html"), "--jobs", "1"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "pantomon report: 3 bags to be judged and drawn, 1 at a time; expected to take about 4 s"
    assert any(re.fullmatch(r"pantomon report: [0-2]/3 bags judged and drawn, \d+ s elapsed, about \d+ s left", line)
               for line in err[1:]), err


def test_analyse_of_many_bags_says_how_long_it_takes(monkeypatch: pytest.MonkeyPatch, bag_dir: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(bags_module, "STATE_FROM_S", 0.5)
    capsys.readouterr()
    assert main(["analyse", str(bag_dir), "--jobs", "2", "--json"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "pantomon analyse: 3 bags to be judged, 2 at a time; expected to take about 1 s"


def _codes(text: str) -> set[int]:
    """The exit codes a text lists ("Exit code 0 when ...; 1 when ...")."""
    start = text.index("Exit code")
    return {int(c) for c in re.findall(r"\b(\d+) when\b", " ".join(text[start:].split()))}


def test_demo_help_and_docs_list_the_same_exit_codes(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--help"]) == 0
    helped = _codes(capsys.readouterr().out)
    usage = (REPO / "docs" / "usage.md").read_text()
    section = usage[usage.index("## pantomon demo"):usage.index("## Sample bags")]
    prose = section[section.index("`logs/<node>.log`"):]
    assert helped == _codes(prose) == {EXIT_OK, EXIT_FAILED, EXIT_ERROR, EXIT_INTERRUPTED}
    block = section[section.index("```"):section.index("```", section.index("```") + 3)]
    assert _codes(block) == helped  # the help the docs show is the help the command gives
