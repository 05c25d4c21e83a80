"""``pantomon simulate``: a shaker test on the model, written as a rosbag2 bag the live graph would record."""

from __future__ import annotations

import argparse
from pathlib import Path

from pantomon_cli import options
from pantomon_core.errors import EXIT_OK, PantomonError
from pantomon_core.rig.shaker import EXCITATIONS


def _excitation_options(args: argparse.Namespace) -> dict[str, float]:
    from pantomon_core.rig.plan import parse_options

    opts: dict[str, float] = {}
    if args.excitation == "release":
        opts["amplitude_m"] = args.amplitude
        opts["hold_s"] = args.hold
        opts["head_offset"] = args.head_offset
    return opts | parse_options(args.excitation_option or ())


def head_offset(text: str) -> float:
    """``--head-offset``: ``rig`` (1), ``paper`` (0) or a fraction of the preload."""
    from pantomon_core.rig.shaker import PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET

    named = {"rig": RIG_HEAD_OFFSET, "paper": PAPER_HEAD_OFFSET}
    if text in named:
        return named[text]
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected rig, paper or a fraction of the preload, got {text!r}") from None


def start_ns(text: str | None) -> int | None:
    """``--start``: ISO 8601 (UTC unless it names its offset) or seconds since the epoch, as ns; None: the
    default instant."""
    import datetime as dt

    if text is None:
        return None
    try:
        seconds = float(text)
    except ValueError:
        try:
            when = dt.datetime.fromisoformat(text)
        except ValueError:
            raise PantomonError(f"--start {text!r}: expected an ISO 8601 time (2026-01-31T08:00:00Z) or seconds "
                                "since the epoch") from None
        seconds = (when if when.tzinfo else when.replace(tzinfo=dt.UTC)).timestamp()
    if not 0.0 <= seconds < 2**62 / 1e9:
        raise PantomonError(f"--start {text!r}: must be after 1970-01-01T00:00:00Z")
    return round(seconds * 1e9)


def cmd_simulate(args: argparse.Namespace) -> int:
    from pantomon_core.io.events import check_unit_id
    from pantomon_core.io.recording_bag import DEFAULT_START_NS, write_recording
    from pantomon_core.model.constants import STANDARD_GRAVITY_MPS2
    from pantomon_core.model.faults import apply_faults
    from pantomon_core.rig.accelerometer import AccelerometerModel
    from pantomon_core.rig.plan import TestPlan
    from pantomon_core.rig.shaker import make_excitation
    from pantomon_core.rig.simulation import SimulationConfig, simulate_test
    from pantomon_core.rig.variation import vary_params

    unit = vary_params(options.params(args.params), args.test_variation,
                       args.seed if args.variation_seed is None else args.variation_seed)
    plant = apply_faults(unit, options.faults(args.fault))
    excitation = make_excitation(args.excitation, **_excitation_options(args))
    bias = tuple(args.bias) if args.bias else (0.0, 0.0, 0.0)
    sensor = AccelerometerModel.with_noise_std(args.noise, args.rate, bias_mps2=bias,
                                               range_mps2=args.range_g * STANDARD_GRAVITY_MPS2,
                                               resolution_mps2=args.resolution)
    config = SimulationConfig(rate_hz=args.rate, duration_s=args.duration, seed=args.seed,
                              frame_sensor=sensor, head_sensor=sensor)
    if Path(args.out).exists():
        raise PantomonError(f"{args.out} exists already; choose another --out")
    unit_id = check_unit_id(args.unit_id) if args.unit_id is not None else None
    first_ns = start_ns(args.start)
    plan = TestPlan(excitation, args.approach, max(0.0, args.duration - args.approach - (excitation.release_s or 0.0)),
                    plant.params, config.coupling, config.limits)
    recording = simulate_test(plant, plan, config)
    write_recording(recording, args.out, storage=args.storage, test_id=args.test_id, with_events=not args.no_events,
                    unit_id=unit_id, start_ns=DEFAULT_START_NS if first_ns is None else first_ns)
    print(f"wrote {args.out}: {recording.t_s.shape[0]} samples per accelerometer at {args.rate:g} Hz, "
          f"{args.duration:g} s, excitation {args.excitation}, faults: "
          f"{', '.join(str(f) for f in plant.faults) or 'none'}")
    return EXIT_OK


def add_parser(sub: argparse._SubParsersAction, help: str) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "simulate", help=help,
                       description="Simulate a shaker test on the model and record the two accelerometers "
                                   "(sensor_msgs/Imu on /pantograph/accel/frame and /pantograph/accel/head), the "
                                   "shaker commands and the test events into a rosbag2 bag, as the live graph "
                                   "publishes them. The test is the exciter's plan: a release test may start with "
                                   "the smooth approach from rest to the preload (--approach).")
    p.add_argument("--out", required=True, metavar="BAG", help="the bag directory to create")
    options.add_params(p)
    options.add_fault(p)
    p.add_argument("--excitation", default="release", choices=sorted(EXCITATIONS),
                   help="excitation profile (default: release, the paper's test and the rig's; --head-offset says "
                        "whose)")
    p.add_argument("--amplitude", type=float, default=0.02, metavar="M",
                   help="release test: preload of the frame, m (default 0.02)")
    p.add_argument("--hold", type=float, default=2.0, metavar="S",
                   help="release test: hold at the preload before the release, s (default 2; with no approach, 0 "
                        "starts the recording at the release)")
    p.add_argument("--head-offset", type=head_offset, default=1.0, metavar="FRACTION",
                   help="release test: where the pan head is held before the release, as a fraction of the preload: "
                        "rig (1, the default: the head follows the frame, as the rig's shaker leaves it), paper (0: "
                        "the head at its equilibrium, the paper's test) or any fraction between; a simulated head "
                        "holder does it (the rig's shaker holds the frame alone)")
    p.add_argument("--approach", type=float, default=0.0, metavar="S",
                   help="release test: the smooth approach from rest to the preload first, s (default 0: the "
                        "recording starts during the hold)")
    p.add_argument("--set", dest="excitation_option", action="append", metavar="NAME=VALUE",
                   help="other excitation options, e.g. --set peak_force_n=40 --set width_s=0.02 (impulse); "
                        "force_n, at_s, on_s (step); force_amplitude_n, f0_hz, f1_hz, sweep_s (chirp); "
                        "force_amplitude_n, frequency_hz, dwell_s (sine)")
    p.add_argument("--duration", type=float, default=75.0, metavar="S", help="recording length, s (default 75)")
    p.add_argument("--rate", type=float, default=1000.0, metavar="HZ", help="sample rate, Hz (default 1000)")
    p.add_argument("--noise", type=float, default=0.0, metavar="MPS2",
                   help="white noise per sample and axis, m/s^2 standard deviation (default 0)")
    p.add_argument("--bias", type=float, nargs=3, metavar=("X", "Y", "Z"), help="sensor bias per axis, m/s^2")
    p.add_argument("--range-g", type=float, default=16.0, metavar="G", help="sensor full scale, g (default 16)")
    p.add_argument("--resolution", type=float, default=0.0, metavar="MPS2",
                   help="sensor resolution (LSB), m/s^2 (default 0: none)")
    p.add_argument("--seed", type=int, default=0, help="noise seed; the same seed gives the same bag")
    p.add_argument("--test-variation", type=float, default=0.0, metavar="FRACTION",
                   help="test-to-test variation of the unit: c_p, k_p, k_s and m_s each multiplied by 1 + FRACTION "
                        "N(0, 1) before the faults (relative 1-sigma; default 0; 0.003 is a typical rig's)")
    p.add_argument("--variation-seed", type=int, default=None, metavar="N",
                   help="seed of the test-to-test variation (default: --seed)")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage (default mcap)")
    p.add_argument("--test-id", default="sim-0001", help="test id in the test events (default sim-0001)")
    p.add_argument("--unit-id", metavar="ID", help="the pantograph's serial in the test events (default: none)")
    p.add_argument("--start", metavar="TIME",
                   help="the first sample's stamp: ISO 8601 (UTC unless an offset is given) or seconds since the "
                        "epoch (default 2025-12-06T05:46:40Z, a fixed instant: the same seed gives the same bag)")
    p.add_argument("--no-events", action="store_true",
                   help="leave out the test events (as a bag from another rig would)")
    p.set_defaults(func=cmd_simulate)
