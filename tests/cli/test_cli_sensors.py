"""The command line with accelerometers as two drivers give them: `pantomon simulate --frame-sensor/--head-sensor`
writes bags with each accelerometer on its own clock (and mount), and `pantomon analyse`, `baseline` and `report`
judge them, told each sensor's mount and delay by their options or the parameter file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pantomon_cli.main import main
from pantomon_core.io.bag import read_bag
from pantomon_core.io.recording_bag import DEFAULT_START_NS
from pantomon_core.io.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC

COMMON = ["--rate", "500", "--noise", "0.02", "--duration", "30", "--seed", "3"]


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("drivers")
    out = {
        "clocks": ["--frame-sensor", "clock_ppm=250", "--frame-sensor", "jitter_s=5e-5", "--frame-sensor",
                   "offset_s=0.0004", "--head-sensor", "rate_hz=400", "--head-sensor", "clock_ppm=-200",
                   "--head-sensor", "jitter_s=2e-5"],
        "leak_xup": ["--fault", "dashpot_leak=0.5", "--frame-sensor", "mount=+x", "--head-sensor", "rate_hz=2000",
                     "--head-sensor", "delay_s=0.003", "--head-sensor", "jitter_s=5e-5"],
    }
    paths = {}
    for name, extra in out.items():
        assert main(["simulate", "--out", str(tmp / name), *COMMON, *extra]) == 0
        paths[name] = tmp / name
    return paths


def _analyse(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, object]:
    code = main(["analyse", "--json", *args])
    out = capsys.readouterr()
    assert code == 0, out.err
    result: dict[str, object] = json.loads(out.out.splitlines()[-1])
    return result


def test_simulate_writes_each_accelerometer_on_its_own_clock(bags: dict[str, Path]) -> None:
    contents = read_bag(bags["clocks"], [FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC])
    frame, head = contents.imu[FRAME_ACCEL_TOPIC], contents.imu[HEAD_ACCEL_TOPIC]
    assert len(frame) == 15_004 and len(head) == 11_998  # 30 s at 500.125 and 399.92 Hz
    period = 1 / (500 * (1 + 250e-6))
    # from the recording's start (the default epoch): the frame's offset, then its clock (stamps in float seconds
    # of the epoch: to 0.24 us)
    err = (frame.stamps_s - DEFAULT_START_NS * 1e-9) - 0.0004 - period * np.arange(len(frame))
    assert float(np.max(np.abs(err))) <= 5e-5 + 1e-6  # the stamps' jitter (and ns rounding)
    assert np.all(np.diff(frame.receive_stamps_ns) >= 0)  # received in the order taken
    leak = read_bag(bags["leak_xup"], [FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC]).imu[FRAME_ACCEL_TOPIC]
    np.testing.assert_allclose(np.median(leak.linear_acceleration, axis=0), [9.80665, 0.0, 0.0], atol=0.01)


def test_analyse_judges_two_clocks_and_a_sensor_mounted_x_up(bags: dict[str, Path],
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    healthy = _analyse(capsys, str(bags["clocks"]))
    assert healthy["verdict"] == "HEALTHY", healthy["reason"]
    sensors = healthy["sensors"]
    assert isinstance(sensors, dict) and sensors["pairing"] == "resampled" and sensors["time_base"] == "head"
    refused = _analyse(capsys, str(bags["leak_xup"]))
    assert refused["verdict"] == "UNKNOWN"
    assert "gravity is on +x" in str(refused["reason"]) and "`--frame-mount +x`" in str(refused["reason"])
    leak = _analyse(capsys, "--frame-mount", "+x", "--head-delay", "0.003", str(bags["leak_xup"]))
    assert leak["verdict"] == "FAULTY", leak["reason"]
    fault = leak["fault"]
    assert isinstance(fault, dict) and fault["type"] == "dashpot_leak"
    assert abs(float(fault["severity"]) - 0.5) < 0.05
    s = leak["sensors"]
    assert isinstance(s, dict) and s["frame"]["mount"] == "+x" and s["head"]["delay_s"] == 0.003


def test_the_parameter_files_sensors_section_and_the_options_over_it(bags: dict[str, Path], tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    rig = tmp_path / "rig.yaml"
    rig.write_text("sensors:\n  frame: {mount: '+x'}\n  head: {delay_s: 0.003}\n")
    from_file = _analyse(capsys, "--params", str(rig), str(bags["leak_xup"]))
    assert from_file["verdict"] == "FAULTY"
    overridden = _analyse(capsys, "--params", str(rig), "--frame-mount", "+z", str(bags["leak_xup"]))
    assert overridden["verdict"] == "UNKNOWN" and "gravity is on +x" in str(overridden["reason"])


def test_baseline_and_report_take_the_sensors_options(bags: dict[str, Path], tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "b.json"
    assert main(["baseline", str(bags["clocks"]), "--out", str(out)]) == 0
    assert json.loads(out.read_text())["rate_hz"] == pytest.approx(400.0, rel=1e-3)  # the time base's rate
    html = tmp_path / "r.html"
    assert main(["report", "--frame-mount", "+x", "--head-delay", "0.003", str(bags["leak_xup"]), "--out",
                 str(html)]) == 0
    assert "1 FAULTY" in capsys.readouterr().out


@pytest.mark.parametrize(("args", "words"), [
    (["--frame-mount", "sideways"], "unknown mount 'sideways'"),
    (["--head-delay", "-1"], "delay must be from 0 to 1 s"),
])
def test_bad_sensor_options_refused_in_one_line(bags: dict[str, Path], capsys: pytest.CaptureFixture[str],
                                                args: list[str], words: str) -> None:
    assert main(["analyse", *args, str(bags["clocks"])]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(("args", "words"), [
    (["--frame-sensor", "rate=800"], "unknown sensor option 'rate'"),
    (["--head-sensor", "jitter_s=1"], "jitter_s must be from 0 to 0.01 s"),
    (["--head-sensor", "mount=+q"], "unknown mount '+q'"),
])
def test_bad_simulated_sensor_options_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
                                              words: str) -> None:
    assert main(["simulate", "--out", str(tmp_path / "x"), *COMMON, *args]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err and not (tmp_path / "x").exists()
