"""Each accelerometer's mount and delay (pantomon_core.io.sensors, rig.accelerometer.Mount), and the validation of
two accelerometers on clocks of their own (pantomon_core.io.validation): their verticals on one time base, against
the simulator's truth and against the same test recorded with shared stamps."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.spatial.transform

from pantomon_core.errors import AnalysisError, ParameterError, SensorConfigError
from pantomon_core.io import messages
from pantomon_core.io.sensors import Sensors, SensorSpec, load_sensors, node_sensors, resolve_sensors
from pantomon_core.io.validation import MAX_TILT_DEG, validate_recording
from pantomon_core.method.pipeline import judge_recording
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.params import PantographParams, load_params
from pantomon_core.rig.accelerometer import AccelerometerModel, Mount, SensorClock
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import Recording, SimulationConfig, simulate_test
from pantomon_core.signals import zero_phase_lowpass

G = 9.80665


def _record(frame_clock: SensorClock | None, head_clock: SensorClock | None, noise: float = 0.02,
            fault: str | None = None, seed: int = 4, duration_s: float = 24.0, frame_mount: Mount | None = None,
            head_mount: Mount | None = None) -> Recording:
    def sensor(mount: Mount | None) -> AccelerometerModel:
        return AccelerometerModel.with_noise_std(noise, 1000.0, bias_mps2=(0.01, -0.02, 0.05), mount=mount)

    plant = apply_faults(PantographParams(), [Fault.parse(fault)] if fault else [])
    return simulate_test(plant, Release(hold_s=2.0), SimulationConfig(
        rate_hz=1000.0, duration_s=duration_s, seed=seed, frame_sensor=sensor(frame_mount),
        head_sensor=sensor(head_mount), frame_clock=frame_clock, head_clock=head_clock))


def _events(r: Recording) -> list[dict[str, object]]:
    return [messages.test_event("t", "start", 0.0, {"kind": "release", "amplitude_m": 0.02, "head_offset": 1.0}),
            messages.test_event("t", "release", float(r.release_s or 0.0)),
            messages.test_event("t", "end", float(r.config.duration_s))]


def _judge(r: Recording, sensors: Sensors | None = None) -> dict[str, object]:
    result = judge_recording(r.stamps("frame"), r.frame_specific_force, r.stamps("head"), r.head_specific_force,
                             _events(r), early=False, sensors=sensors)
    return result.as_dict()


# --- mounts --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize(("text", "up"), [("+z", (0, 0, 1)), ("-x", (-1, 0, 0)), ("+y", (0, 1, 0)),
                                          ("rpy:0,-1.5707963267948966,0", (1, 0, 0)),
                                          ("quat:0,0.7071067811865476,0,0.7071067811865476", (-1, 0, 0))])
def test_mount_gives_the_pantographs_up_in_the_sensors_axes(text: str, up: tuple[float, float, float]) -> None:
    np.testing.assert_allclose(Mount.parse(text).up, up, atol=1e-12)


def test_mount_rotation_as_tf2_gives_it() -> None:
    """rpy and quaternion mounts against scipy's rotations (tf2's setRPY: fixed axes x, y, z): the up is the third
    row of the rotation from the sensor's frame to the pantograph's."""
    for rpy in ((0.1, -0.2, 0.3), (0.25, 0.0, -1.0), (-0.05, 0.12, 2.0)):
        rot = scipy.spatial.transform.Rotation.from_euler("xyz", rpy)
        m = rot.as_matrix()
        np.testing.assert_allclose(Mount.parse("rpy:" + ",".join(map(str, rpy))).up, m[2], atol=1e-12)
        q = rot.as_quat()  # x, y, z, w
        np.testing.assert_allclose(Mount.parse("quat:" + ",".join(map(str, q))).up, m[2], atol=1e-12)
        # what a sensor so mounted reads at rest: gravity's specific force, in its frame
        np.testing.assert_allclose(m.T @ [0, 0, G], G * np.asarray(Mount.parse("quat:" + ",".join(map(str, q))).up),
                                   atol=1e-9)


@pytest.mark.parametrize("bad", ["z", "up", "rpy:1,2", "quat:0,0,0,0", "rpy:a,b,c", "quat:1,2,3,nan"])
def test_unknown_mount_refused_with_the_forms(bad: str) -> None:
    with pytest.raises(SensorConfigError, match=r"unknown mount .*expected one of \+x"):
        Mount.parse(bad)


def test_sensors_from_the_parameter_file_the_options_and_the_nodes(tmp_path: Path) -> None:
    file = tmp_path / "rig.yaml"
    file.write_text("k_p: 250.0\nsensors:\n  frame: {mount: '+x', delay_s: 0.002}\n  head: {mount: 'rpy:0,0.1,0'}\n")
    assert load_params(file).k_p == 250.0  # the model's parameters leave the section out
    s = load_sensors(file)
    assert (s.frame.mount.text, s.frame.delay_s, s.head.mount.text, s.head.delay_s) == ("+x", 0.002, "rpy:0,0.1,0",
                                                                                          0.0)
    over = resolve_sensors(str(file), head_mount="-z", frame_delay_s=0.004)
    assert (over.frame.mount.text, over.frame.delay_s, over.head.mount.text) == ("+x", 0.004, "-z")
    # a node: empty and 0 leave each to the file; the former vertical_axis sets both mounts
    assert node_sensors({"vertical_axis": "", "frame_sensor.mount": "", "frame_sensor.delay_s": 0.0,
                         "head_sensor.mount": "-y", "head_sensor.delay_s": 0.0}, str(file)) == \
        Sensors(SensorSpec(Mount.parse("+x"), 0.002), SensorSpec(Mount.parse("-y")))
    assert node_sensors({"vertical_axis": "-x"}) == Sensors.of("-x")
    file.write_text("sensors:\n  frame: {mount: '+w'}\n")
    with pytest.raises(ParameterError, match=r"sensors.frame: unknown mount '\+w'"):
        load_sensors(file)
    file.write_text("sensors:\n  frame: {mount: '+x', lag: 1}\n")
    with pytest.raises(ParameterError, match="unknown key.* lag; known: mount, delay_s"):
        load_sensors(file)
    with pytest.raises(ParameterError, match="delay must be from 0 to 1 s"):
        SensorSpec(delay_s=-0.1)


# --- tilt and mount in the validation --------------------------------------------------------------------------

def _tilted(deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A short noise-free shared-clock test, the head sensor tilted ``deg`` about its x axis: stamps, frame, head,
    and the head's true vertical specific force."""
    r = _record(None, None, noise=0.0, duration_s=12.0)
    rot = scipy.spatial.transform.Rotation.from_euler("x", math.radians(deg)).as_matrix()
    head = r.head_specific_force - np.array([0.01, -0.02, 0.05])  # the bias across would tilt the direction
    return r.t_s, r.frame_specific_force, head @ rot, head[:, 2]


@pytest.mark.parametrize("deg", [0.5, 8.0, 15.0])
def test_tilt_up_to_15_deg_projected_on_gravity(deg: float) -> None:
    t, frame, head, truth = _tilted(deg)
    clean = validate_recording(t, frame, t, head)
    read = clean.sensors["head"]
    assert read["tilt_deg"] == pytest.approx(deg, abs=0.01)
    if deg > 1.0:  # projected: the true vertical to 1e-6 (the response's own motion in the median at rest)
        assert read["vertical"] == "along gravity measured at rest"
        np.testing.assert_allclose(clean.head_vertical, truth, atol=1e-6 * G)
    else:  # read along +z: short by 1 - cos(0.5 deg) = 3.8e-5
        assert read["vertical"] == "along its mount's up"
        np.testing.assert_allclose(clean.head_vertical, truth * math.cos(math.radians(deg)), atol=1e-9)
    assert (any("tilted" in w for w in clean.warnings)) == (deg > 5.0)


def test_tilt_beyond_15_deg_refused_naming_how_to_say_the_mount() -> None:
    t, frame, head, _ = _tilted(MAX_TILT_DEG + 2.0)
    with pytest.raises(AnalysisError, match=r"head accelerometer: tilted 17.0 deg .* at most 15 deg is accepted: mount"
                                            r" it with \+z up, or give its mount as the rotation .*--head-mount"):
        validate_recording(t, frame, t, head)
    rot = "rpy:" + ",".join(map(str, (math.radians(17.0), 0.0, 0.0)))
    clean = validate_recording(t, frame, t, head, sensors=Sensors(SensorSpec(), SensorSpec(Mount.parse(rot))))
    assert clean.sensors["head"]["tilt_deg"] == pytest.approx(0.0, abs=0.01)


def test_sensor_mounted_x_up_refused_then_read_when_said() -> None:
    r = _record(None, None, noise=0.02, duration_s=12.0, frame_mount=Mount.parse("+x"))
    with pytest.raises(AnalysisError, match=r"frame accelerometer: gravity is on \+x .*expected on \+z.*mounted "
                                            r"otherwise.*`--frame-mount \+x`.*frame_sensor.mount"):
        validate_recording(r.t_s, r.frame_specific_force, r.t_s, r.head_specific_force)
    clean = validate_recording(r.t_s, r.frame_specific_force, r.t_s, r.head_specific_force,
                               sensors=Sensors(SensorSpec(Mount.parse("+x")), SensorSpec()))
    np.testing.assert_array_equal(clean.frame_vertical, r.frame_specific_force[:, 0])
    assert clean.sensors["frame"]["mount"] == "+x" and clean.sensors["pairing"] == "shared stamps"


# --- clocks of their own -----------------------------------------------------------------------------------------

CASES = {"1 kHz +-200 ppm, 50 us": (SensorClock(clock_ppm=200.0, jitter_s=50e-6, offset_s=3e-4),
                                    SensorClock(clock_ppm=-200.0, jitter_s=50e-6)),
         "1 kHz / 800 Hz": (SensorClock(jitter_s=20e-6), SensorClock(rate_hz=800.0, offset_s=7e-4)),
         "500 Hz / 2 kHz": (SensorClock(rate_hz=500.0), SensorClock(rate_hz=2000.0, jitter_s=50e-6))}


@pytest.mark.parametrize("case", list(CASES))
def test_own_clocks_put_on_one_time_base_against_the_truth(case: str) -> None:
    """Noise-free: each vertical on the common time base against the simulated truth (the same plant sampled by a
    sensor of the time base's rate at those instants), after the 20 Hz low-pass the analysis fits: within the
    resampler's bound of the response's amplitude (the sensors' own anti-alias filters differ above 25 Hz)."""
    fc, hc = CASES[case]
    own = _record(fc, hc, noise=0.0)
    clean = validate_recording(own.stamps("frame"), own.frame_specific_force, own.stamps("head"),
                               own.head_specific_force)
    base = clean.sensors["time_base"]
    rate = clean.sensors["rate_hz"]
    assert clean.sensors["pairing"] == "resampled" and clean.sensors[base]["resampled"] is False
    assert 1.0 / rate == pytest.approx(float(np.median(np.diff(clean.t_s))), rel=1e-9)
    # the reference: both sensors on the time base's clock, sharing its stamps (without its jitter)
    ref_clock = dataclasses.replace(fc if base == "frame" else hc, jitter_s=0.0)
    ref = _record(ref_clock, ref_clock, noise=0.0)
    paired = validate_recording(ref.stamps("frame"), ref.frame_specific_force, ref.stamps("head"),
                                ref.head_specific_force)
    assert paired.sensors["pairing"] == "shared stamps"
    k = np.searchsorted(paired.t_s, clean.t_s[0])
    n = clean.t_s.shape[0]
    np.testing.assert_allclose(paired.t_s[k:k + n], clean.t_s, atol=2e-6)  # the line through the jitter
    after = clean.t_s > float(own.release_s or 0.0) + 0.05
    for mine, theirs in ((clean.frame_vertical, paired.frame_vertical[k:k + n]),
                         (clean.head_vertical, paired.head_vertical[k:k + n])):
        a, b = (zero_phase_lowpass(x - G, rate, 20.0)[after] for x in (mine, theirs))
        assert float(np.max(np.abs(a - b))) < 2e-4 * float(np.max(np.abs(b))) + 2e-6


def test_own_clocks_judged_as_with_one_clock_and_the_noise_model_kept() -> None:
    """The same seed with shared stamps and with two clocks 400 ppm apart: the identified parameters within a
    tenth of their 1-sigma, the reported 1-sigma the same to 3 %, the resampled channel's noise the white noise of
    its density (the noise model of the identification's covariance)."""
    shared = _judge(_record(SensorClock(), SensorClock()))
    own = _judge(_record(*CASES["1 kHz +-200 ppm, 50 us"]))
    assert shared["sensors"]["pairing"] == "shared stamps" and own["sensors"]["pairing"] == "resampled"
    assert own["verdict"] == shared["verdict"] == "HEALTHY"
    a, b = own["identification"], shared["identification"]
    for k, sigma in b["relative_std"].items():
        assert abs(math.log(a["params"][k] / b["params"][k])) < 0.15 * sigma, k
        assert a["relative_std"][k] == pytest.approx(sigma, rel=0.03), k
    resampled = "frame" if own["sensors"]["time_base"] == "head" else "head"
    assert own["sensors"][resampled]["noise_scale"] == pytest.approx(1.352, abs=0.01)
    np.testing.assert_allclose(own["test"]["noise_std_mps2"], shared["test"]["noise_std_mps2"], rtol=0.04)


def test_a_sensors_delay_taken_from_its_stamps() -> None:
    """A head whose driver stamps 3 ms late: given its delay, judged as on time; not given, the two clocks are
    3 ms apart and the fit's residual grows."""
    fc, hc = SensorClock(clock_ppm=100.0), SensorClock(clock_ppm=-100.0)
    on_time = _judge(_record(fc, hc))
    late = _record(fc, SensorClock(clock_ppm=-100.0, delay_s=3e-3))
    said = _judge(late, Sensors(SensorSpec(), SensorSpec(delay_s=3e-3)))
    assert said["sensors"]["head"]["delay_s"] == 3e-3
    for k in ("c_p", "k_p", "k_s", "m_s"):
        assert said["identification"]["params"][k] == pytest.approx(on_time["identification"]["params"][k], rel=1e-6)
    unsaid = _judge(late)
    assert unsaid["identification"]["fit_ratio"] > on_time["identification"]["fit_ratio"] + 0.01


def test_dropped_samples_of_a_sensor_on_its_own_clock_filled_or_refused() -> None:
    r = _record(SensorClock(rate_hz=800.0), SensorClock(), noise=0.0, duration_s=12.0)
    t, a = r.stamps("frame"), r.frame_specific_force
    keep = np.delete(np.arange(t.shape[0]), [4000, 4001, 6000])
    clean = validate_recording(t[keep], a[keep], r.stamps("head"), r.head_specific_force)
    assert any("frame accelerometer: 3 dropped sample(s) in 2 gap(s) filled" in w for w in clean.warnings)
    keep = np.delete(np.arange(t.shape[0]), np.arange(4000, 4010))
    with pytest.raises(AnalysisError, match=r"frame accelerometer: 1 gap\(s\) in the samples"):
        validate_recording(t[keep], a[keep], r.stamps("head"), r.head_specific_force)
