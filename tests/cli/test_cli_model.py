"""The ``pantomon`` command line for the model verbs (modal, simulate): output, help, and refusals as a
one-line message with exit code 2, never a traceback."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pantomon_cli.main import main

REPO = Path(__file__).resolve().parents[2]
PANTOMON = REPO / ".venv" / "bin" / "pantomon"
PAPER_TABLE = [
    (-1.0862, 3.1236, 0.5263, 0.3284, 0.4971),
    (-2.1889, 24.9973, 3.9937, 0.0872, 3.9784),
]


def _command() -> list[str]:
    if PANTOMON.exists():
        return [str(PANTOMON)]
    return [sys.executable, "-m", "pantomon_cli.main"]


def test_modal_json_reproduces_the_spec_table() -> None:
    proc = subprocess.run([*_command(), "modal", "--json"], capture_output=True, text=True, timeout=60,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    modes = json.loads(proc.stdout)["modes"]
    assert len(modes) == 2
    for mode, (real, im, f_n, zeta, f_d) in zip(modes, PAPER_TABLE, strict=True):
        assert mode["pole_real"] == pytest.approx(real, rel=1e-3)
        assert mode["pole_imag"] == pytest.approx(im, rel=1e-3)
        assert mode["natural_frequency_hz"] == pytest.approx(f_n, rel=1e-3)
        assert mode["damping_ratio"] == pytest.approx(zeta, rel=1e-3)
        assert mode["damped_frequency_hz"] == pytest.approx(f_d, rel=1e-3)


def test_refusal_in_a_real_process_has_no_traceback(tmp_path) -> None:
    proc = subprocess.run([*_command(), "modal", "--fault", "dashpot_leak=2"], capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.strip().splitlines() == [
        "pantomon modal: error: argument --fault: fault dashpot_leak: severity must be a fraction in [0, 1], got 2.0"]


def _modes(capsys, *args: str) -> list[dict[str, float]]:
    assert main(["modal", "--json", *args]) == 0
    out = capsys.readouterr().out
    modes: list[dict[str, float]] = json.loads(out)["modes"]
    return modes


def test_modal_with_faults(capsys) -> None:
    f_d = [m["damped_frequency_hz"] for m in _modes(capsys, "--fault", "dashpot_leak=0.9")]
    assert f_d[0] == pytest.approx(0.5221, rel=1e-3) and f_d[1] == pytest.approx(4.0238, rel=1e-3)
    # faults compose: two 50 % leaks are a 75 % leak
    twice = _modes(capsys, "--fault", "dashpot_leak=0.5", "--fault", "dashpot_leak=0.5")
    assert twice == _modes(capsys, "--fault", "dashpot_leak=0.75")


def test_modal_with_a_parameter_file(tmp_path, capsys) -> None:
    params = tmp_path / "raised.yaml"
    params.write_text("c_p: 0\n")
    modes = _modes(capsys, "--params", str(params))
    assert [m["damping_ratio"] for m in modes] == pytest.approx([0.0, 0.0], abs=1e-12)
    # the undamped frequencies of the chain, by hand: det(K - w^2 M) = 0
    m_p, m_s, k_p, k_s = 8.0621, 15.0, 256.99, 3242.0
    b = (k_p + k_s) / m_p + k_s / m_s
    c = k_p * k_s / (m_p * m_s)
    w2 = [(b - (b * b - 4 * c) ** 0.5) / 2, (b + (b * b - 4 * c) ** 0.5) / 2]
    assert [m["natural_frequency_hz"] for m in modes] == pytest.approx([math.sqrt(x) / (2 * math.pi) for x in w2],
                                                                     rel=1e-10)


def test_modal_text_output(capsys) -> None:
    assert main(["modal"]) == 0
    out = capsys.readouterr().out
    assert "-1.0861 ± 3.1243i" in out and "0.5264" in out and "3.9785" in out
    assert main(["modal", "--fault", "hinge_friction=0.5"]) == 0
    assert "nonlinear faults (friction, free play) do not enter the modal analysis" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["modal", "--fault", "worn_strip=0.5"], "unknown fault kind 'worn_strip'; known: dashpot_leak"),
        (["modal", "--fault", "dashpot_leak"], "expected KIND=SEVERITY"),
        (["modal", "--fault", "head_mass_change=-1"], "severity must be > -1"),
        (["modal", "--fault", "principal_spring_loss=1"], "parameter k_p"),
        (["modal", "--params", "/nonexistent/params.yaml"], "argument --params: no such file"),
        (["simulate", "--out", "{tmp}/b", "--excitation", "step", "--set", "force_n=150"],
         "step: predicted frame stroke"),
        (["simulate", "--out", "{tmp}/b", "--excitation", "impulse", "--set", "peak_force_n=500"],
         "impulse: force 500 N is beyond the shaker's force limit 200 N"),
        (["simulate", "--out", "{tmp}/b", "--excitation", "sine", "--set", "frequency_hz=80"],
         "sine: frequency 80 Hz is beyond the shaker's bandwidth 50 Hz"),
        (["simulate", "--out", "{tmp}/b", "--excitation", "impulse", "--set", "peak_force_n=nan"],
         "impulse: force must be a number"),
        (["simulate", "--out", "{tmp}/b", "--amplitude", "0.08"], "release: preload 0.08 m is beyond the stroke"),
        (["simulate", "--out", "{tmp}/b", "--hold", "80"], "--duration 75: .* leave no response to record"),
        (["simulate", "--out", "{tmp}/b", "--set", "bogus=1"], "excitation release: .*bogus"),
        (["simulate", "--out", "{tmp}/b", "--set", "hold_s"], "expected NAME=VALUE"),
        (["simulate", "--out", "{tmp}/b", "--rate", "0"], "argument --rate: sample rate must be between"),
        (["simulate", "--out", "{tmp}/b", "--rate", "5"], "sample rate must be between 10 Hz and 100 kHz"),
        (["simulate", "--out", "{tmp}/b", "--duration", "-1"], "duration must be between"),
        (["simulate", "--out", "{tmp}/b", "--seed", "-1"], "seed must be a non-negative integer"),
        (["simulate", "--out", "{tmp}/b", "--noise", "-0.1"], "noise must be a non-negative number"),
        (["simulate", "--out", "{tmp}/b", "--range-g", "0"], "range must be positive"),
        (["simulate", "--out", "{tmp}/b", "--resolution", "-1"], "resolution must be >= 0"),
        (["simulate", "--out", "{tmp}/b", "--test-id", "two words", "--duration", "3", "--hold", "0.5"],
         "test_id"),
        (["simulate", "--out", "{tmp}", "--duration", "3"], "exists already"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args: list[str], message: str) -> None:
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"pantomon {args[0]}: error: ")
    assert re.search(message.replace("the stroke", "the shaker's stroke"), lines[0]), lines[0]
    assert "Traceback" not in captured.err
    assert not (tmp_path / "b").exists()  # nothing half-written


@pytest.mark.parametrize("verb", [[], ["modal"], ["simulate"]])
def test_help_on_every_verb(capsys, verb: list[str]) -> None:
    assert main([*verb, "--help"]) == 0
    assert "usage: pantomon" in capsys.readouterr().out


def test_usage_errors_exit_2_with_one_line(capsys) -> None:
    for argv in (["modal", "--bogus"], ["simulate"], ["simulate", "--out", "x", "--rate", "fast"], []):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        assert err.startswith("pantomon") and ": error: " in err
