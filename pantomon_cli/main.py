"""The ``pantomon`` command: everything a user does on the rig computer without the ``ros2`` tool.

Verbs that need ROS (the live graph) import rclpy only when they run.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from pantomon_core.errors import PantomonError
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.lumped import modal_analysis
from pantomon_core.model.params import PantographParams, load_params
from pantomon_core.rig.accelerometer import STANDARD_GRAVITY_MPS2, AccelerometerModel
from pantomon_core.rig.shaker import EXCITATIONS, make_excitation

EXIT_OK = 0
EXIT_ERROR = 2

VERB_MODULES: tuple[str, ...] = ("pantomon_cli.analyse", "pantomon_cli.baseline", "pantomon_cli.record",
                                 "pantomon_cli.report", "pantomon_cli.demo")
"""Modules that add verbs: each has ``add_parser(subparsers)`` and must not import rclpy at import time
(a verb that needs ROS imports it when it runs)."""


def _params(path: str | None) -> PantographParams:
    return load_params(path) if path else PantographParams()


def _faults(specs: Sequence[str] | None) -> list[Fault]:
    return [Fault.parse(s) for s in specs or ()]


def _add_params_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", metavar="FILE",
                   help="model parameters, YAML or JSON (fields m_p, m_s, k_p, k_s, c_p, c_s in SI units); "
                        "default: the paper's operating point s_p = 2.166 m")


def _add_fault_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fault", action="append", metavar="KIND=SEVERITY",
                   help="apply a fault (repeatable; faults compose). KIND: dashpot_leak, "
                        "principal_spring_loss, head_spring_loss (fractions 0..1), head_mass_change (signed "
                        "fraction), hinge_friction, head_free_play (fractions of the 0.02 m reference), "
                        "e.g. dashpot_leak=0.9")


def cmd_modal(args: argparse.Namespace) -> int:
    plant = apply_faults(_params(args.params), _faults(args.fault))
    result = modal_analysis(plant.params)
    if args.json:
        print(json.dumps(result.as_dict()))
        return EXIT_OK
    if not plant.is_linear:
        print("note: nonlinear faults (friction, free play) do not enter the modal analysis")
    print(f"{'mode':>4} {'pole (1/s)':>24} {'f_n (Hz)':>9} {'zeta':>7} {'f_d (Hz)':>9}")
    for i, m in enumerate(result.modes, 1):
        pole = f"{m.pole.real:.4f} ± {m.pole.imag:.4f}i"
        print(f"{i:>4} {pole:>24} {m.natural_frequency_hz:9.4f} {m.damping_ratio:7.4f} "
              f"{m.damped_frequency_hz:9.4f}")
    for r in result.real_poles:
        print(f"real pole {r:.4f} 1/s (overdamped)")
    return EXIT_OK


def _excitation_options(args: argparse.Namespace) -> dict[str, float]:
    opts: dict[str, float] = {}
    if args.excitation == "release":
        opts["amplitude_m"] = args.amplitude
        opts["hold_s"] = args.hold
    for item in args.excitation_option or ():
        key, sep, value = item.partition("=")
        if not sep:
            raise PantomonError(f"--set {item!r}: expected NAME=VALUE")
        try:
            opts[key] = float(value)
        except ValueError:
            raise PantomonError(f"--set {item!r}: {value!r} is not a number") from None
    return opts


def cmd_simulate(args: argparse.Namespace) -> int:
    from pantomon_core.io.recording_bag import write_recording
    from pantomon_core.rig.simulation import SimulationConfig, simulate_test

    plant = apply_faults(_params(args.params), _faults(args.fault))
    excitation = make_excitation(args.excitation, **_excitation_options(args))
    bias = tuple(args.bias) if args.bias else (0.0, 0.0, 0.0)
    sensor = AccelerometerModel.with_noise_std(args.noise, args.rate, bias_mps2=bias,
                                               range_mps2=args.range_g * STANDARD_GRAVITY_MPS2,
                                               resolution_mps2=args.resolution)
    config = SimulationConfig(rate_hz=args.rate, duration_s=args.duration, seed=args.seed,
                              frame_sensor=sensor, head_sensor=sensor)
    if Path(args.out).exists():
        raise PantomonError(f"{args.out} exists already; choose another --out")
    recording = simulate_test(plant, excitation, config)
    write_recording(recording, args.out, storage=args.storage, test_id=args.test_id,
                    with_events=not args.no_events)
    print(f"wrote {args.out}: {recording.t_s.shape[0]} samples per accelerometer at {args.rate:g} Hz, "
          f"{args.duration:g} s, excitation {args.excitation}, faults: "
          f"{', '.join(str(f) for f in plant.faults) or 'none'}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pantomon",
        description="Pantograph suspension health from one shaker test: model, simulation, analysis and the "
                    "live ROS 2 rig. Units are SI throughout.",
    )
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True)

    p = sub.add_parser("modal", help="modal analysis of the 2-DOF model (poles, frequencies, damping)",
                       description="Modal analysis of the lumped 2-DOF model, modes sorted by natural "
                                   "frequency: pole, natural frequency, damped frequency, damping ratio.")
    _add_params_option(p)
    _add_fault_option(p)
    p.add_argument("--json", action="store_true", help="print JSON: {\"modes\": [...]} in SI units")
    p.set_defaults(func=cmd_modal)

    p = sub.add_parser("simulate", help="simulate a shaker test and write it as a rosbag2 bag",
                       description="Simulate a shaker test on the model and record the two accelerometers "
                                   "(sensor_msgs/Imu on /pantograph/accel/frame and /pantograph/accel/head), "
                                   "the shaker commands and the test events into a rosbag2 bag.")
    p.add_argument("--out", required=True, metavar="BAG", help="the bag directory to create")
    _add_params_option(p)
    _add_fault_option(p)
    p.add_argument("--excitation", default="release", choices=sorted(EXCITATIONS),
                   help="excitation profile (default: release, the paper's test)")
    p.add_argument("--amplitude", type=float, default=0.02, metavar="M",
                   help="release test: preload of the frame, m (default 0.02)")
    p.add_argument("--hold", type=float, default=2.0, metavar="S",
                   help="release test: recorded hold at the preload before the release, s (default 2; "
                        "0 starts the recording at the release)")
    p.add_argument("--set", dest="excitation_option", action="append", metavar="NAME=VALUE",
                   help="other excitation options, e.g. --set peak_force_n=40 --set width_s=0.02 (impulse); "
                        "force_n, at_s, on_s (step); force_amplitude_n, f0_hz, f1_hz, sweep_s (chirp); "
                        "force_amplitude_n, frequency_hz, dwell_s (sine)")
    p.add_argument("--duration", type=float, default=75.0, metavar="S",
                   help="recording length, s (default 75)")
    p.add_argument("--rate", type=float, default=1000.0, metavar="HZ", help="sample rate, Hz (default 1000)")
    p.add_argument("--noise", type=float, default=0.0, metavar="MPS2",
                   help="white noise per sample and axis, m/s^2 standard deviation (default 0)")
    p.add_argument("--bias", type=float, nargs=3, metavar=("X", "Y", "Z"), help="sensor bias per axis, m/s^2")
    p.add_argument("--range-g", type=float, default=16.0, metavar="G",
                   help="sensor full scale, g (default 16)")
    p.add_argument("--resolution", type=float, default=0.0, metavar="MPS2",
                   help="sensor resolution (LSB), m/s^2 (default 0: none)")
    p.add_argument("--seed", type=int, default=0, help="noise seed; the same seed gives the same bag")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="bag storage (default mcap)")
    p.add_argument("--test-id", default="sim-0001", help="test id in the test events (default sim-0001)")
    p.add_argument("--no-events", action="store_true",
                   help="leave out the test events (as a bag from another rig would)")
    p.set_defaults(func=cmd_simulate)

    for module_name in VERB_MODULES:
        module = importlib.import_module(module_name)
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.func(args)
    except PantomonError as exc:
        print(f"pantomon {args.verb}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"pantomon {args.verb}: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
