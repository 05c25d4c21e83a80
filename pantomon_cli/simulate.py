"""``pantomon simulate``: a shaker test on the model, written as a rosbag2 bag the live graph would record."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from pantomon_cli import options
from pantomon_core.errors import EXIT_OK, PantomonError
from pantomon_core.rig.shaker import EXCITATIONS

DEFAULT_APPROACH_S = 5.0
"""The approach of each release of a test of several releases when --approach is not given, s (the exciter's)."""
DEFAULT_SETTLE_S = 15.0
"""--settle's default, s (:data:`pantomon_core.rig.plan.DEFAULT_SETTLE_S`; written here too, so that --help imports
no numerical library: a test compares them)."""
MAX_SETTLE_S = 600.0
"""--settle's largest value, s (as the exciter's ``excitation.settle_s``)."""


def _excitation_options(args: argparse.Namespace) -> dict[str, float]:
    from pantomon_core.rig.plan import parse_options

    opts: dict[str, float] = {}
    if args.excitation == "release":
        opts["amplitude_m"] = args.amplitude
        opts["hold_s"] = args.hold
        opts["head_offset"] = args.head_offset
    return opts | parse_options(args.excitation_option or ())


# --- each option's value checked by the core's own rule when the command line is parsed (options.checked) ----
def _release(name: str) -> Callable[[float], object]:
    def check(value: float) -> None:
        from pantomon_core.rig.shaker import ShakerLimits, make_excitation

        make_excitation("release", **{name: value}).check_commands(ShakerLimits())

    return check


def _releases(value: float) -> object:
    from pantomon_core.rig.plan import TestPlan
    from pantomon_core.rig.shaker import make_excitation

    return TestPlan(make_excitation("release"), approach_s=1.0, releases=int(value))


def _approach(value: float) -> object:
    from pantomon_core.rig.plan import TestPlan
    from pantomon_core.rig.shaker import make_excitation

    return TestPlan(make_excitation("release"), approach_s=value)


def _config(name: str) -> Callable[[float], object]:
    def check(value: float) -> object:
        from pantomon_core.rig.simulation import SimulationConfig

        return SimulationConfig(**{name: value})  # type: ignore[arg-type]

    return check


def _sensor(name: str, in_g: bool = False) -> Callable[[float], object]:
    def check(value: float) -> object:
        from pantomon_core.model.constants import STANDARD_GRAVITY_MPS2
        from pantomon_core.rig.accelerometer import AccelerometerModel

        if name == "noise":
            return AccelerometerModel.with_noise_std(value, 1000.0)
        return AccelerometerModel(**{name: value * (STANDARD_GRAVITY_MPS2 if in_g else 1.0)})  # type: ignore[arg-type]

    return check


def _variation(fraction: float = 0.0, seed: int = 0) -> object:
    from pantomon_core.model.params import PantographParams
    from pantomon_core.rig.variation import vary_params

    return vary_params(PantographParams(), fraction, seed)


def _excitation_option(text: str) -> object:
    from pantomon_core.rig.plan import parse_options

    return parse_options([text])


def _test_id(text: str) -> None:
    from pantomon_core.io import messages

    messages.validate("test_event", messages.test_event(text, "start", 0.0))


def head_offset(text: str) -> float:
    """``--head-offset``: ``rig`` (1), ``paper`` (0) or a fraction of the preload."""
    from pantomon_core.rig.shaker import PAPER_HEAD_OFFSET, RIG_HEAD_OFFSET

    named = {"rig": RIG_HEAD_OFFSET, "paper": PAPER_HEAD_OFFSET}
    if text in named:
        return named[text]
    try:
        return float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected rig, paper or a fraction of the preload, got {text!r}") from exc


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
        except ValueError as exc:
            raise PantomonError(f"--start {text!r}: expected an ISO 8601 time (2026-01-31T08:00:00Z) or seconds "
                                "since the epoch") from exc
        seconds = (when if when.tzinfo else when.replace(tzinfo=dt.UTC)).timestamp()
    if not 0.0 <= seconds < 2**62 / 1e9:
        raise PantomonError(f"--start {text!r}: must be after 1970-01-01T00:00:00Z and before 2116")
    return round(seconds * 1e9)


def cmd_simulate(args: argparse.Namespace) -> int:
    from pantomon_core.io.recording_bag import DEFAULT_START_NS, write_recording
    from pantomon_core.model.constants import STANDARD_GRAVITY_MPS2
    from pantomon_core.model.faults import apply_faults
    from pantomon_core.rig.accelerometer import AccelerometerModel, SensorClock
    from pantomon_core.rig.plan import TestPlan
    from pantomon_core.rig.shaker import make_excitation

    if args.releases > 1 and args.excitation != "release":
        raise PantomonError(f"--releases {args.releases}: only a release test has several releases")
    from pantomon_core.rig.simulation import SimulationConfig, simulate_test
    from pantomon_core.rig.variation import vary_params

    unit = vary_params(options.params(args.params), args.test_variation,
                       args.seed if args.variation_seed is None else args.variation_seed)
    plant = apply_faults(unit, options.faults(args.fault))
    try:
        excitation = make_excitation(args.excitation, **_excitation_options(args))
    except PantomonError as exc:  # each release option was checked alone when parsed: here the --set ones
        raise PantomonError(f"--excitation {args.excitation} --set: {exc}") from exc
    bias = tuple(args.bias) if args.bias else (0.0, 0.0, 0.0)
    sensors: dict[str, AccelerometerModel] = {}
    clocks: dict[str, SensorClock | None] = {}
    for role in ("frame", "head"):
        given = getattr(args, f"{role}_sensor")
        clock, mount = SensorClock.options(given) if given else (None, None)
        clocks[role] = clock
        sensors[role] = AccelerometerModel.with_noise_std(args.noise, args.rate, bias_mps2=bias,
                                                          range_mps2=args.range_g * STANDARD_GRAVITY_MPS2,
                                                          resolution_mps2=args.resolution, mount=mount)
    if any(clock is not None for clock in clocks.values()):  # each on its own clock: both
        clocks = {role: clock or SensorClock() for role, clock in clocks.items()}
    config = SimulationConfig(rate_hz=args.rate, duration_s=args.duration, seed=args.seed,
                              frame_sensor=sensors["frame"], head_sensor=sensors["head"],
                              frame_clock=clocks["frame"], head_clock=clocks["head"])
    if Path(args.out).exists():
        raise PantomonError(f"{args.out} exists already; choose another --out")
    unit_id = args.unit_id
    first_ns = start_ns(args.start)
    releases = args.releases
    approach = args.approach if args.approach is not None else (DEFAULT_APPROACH_S if releases > 1 else 0.0)
    before = (releases - 1) * (approach + (excitation.release_s or 0.0) + args.settle) if releases > 1 else 0.0
    if before + approach + (excitation.release_s or 0.0) >= args.duration:
        raise PantomonError(f"--duration {args.duration:g}: the approach ({approach:g} s) and the hold "
                            f"({excitation.release_s or 0.0:g} s){' of each release and the settles' if before else ''}"
                            " leave no response to record; record longer, or shorten --approach and --hold"
                            f"{' (or fewer --releases, a shorter --settle)' if before else ''}")
    plan = TestPlan(excitation, approach, max(0.0, args.duration - before - approach - (excitation.release_s or 0.0)),
                    plant.params, config.coupling, config.limits, releases, args.settle)
    recording = simulate_test(plant, plan, config)
    options.written("--out", args.out, lambda: write_recording(
        recording, args.out, storage=args.storage, test_id=args.test_id, with_events=not args.no_events,
        unit_id=unit_id, start_ns=DEFAULT_START_NS if first_ns is None else first_ns))
    if config.own_clocks:
        counts = (f"{recording.frame_specific_force.shape[0]} frame and {recording.head_specific_force.shape[0]} "
                  "head samples, each accelerometer on its own clock")
    else:
        counts = f"{recording.t_s.shape[0]} samples per accelerometer at {args.rate:g} Hz"
    several = f" ({releases} releases)" if releases > 1 else ""
    print(f"wrote {args.out}: {counts}, {args.duration:g} s, excitation {args.excitation}{several}, faults: "
          f"{', '.join(str(f) for f in plant.faults) or 'none'}")
    return EXIT_OK


def _sensor_option(pair: str) -> None:
    """One ``--frame-sensor``/``--head-sensor`` ``KEY=VALUE``, checked by the sensor's own rule."""
    from pantomon_core.rig.accelerometer import SensorClock

    SensorClock.options([pair])


def add_parser(sub: argparse._SubParsersAction, help: str) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "simulate", help=help,
                       description="Simulate a shaker test on the model and record the two accelerometers "
                                   "(sensor_msgs/Imu on /pantograph/accel/frame and /pantograph/accel/head), the "
                                   "shaker commands and the test events into a rosbag2 bag, as the live graph "
                                   "publishes them. The test is the exciter's plan: a release test may start with "
                                   "the smooth approach from rest to the preload (--approach).")
    p.add_argument("--out", required=True, metavar="BAG", type=options.output_dir(),
                   help="the bag directory to create")
    options.add_params(p)
    options.add_fault(p)
    p.add_argument("--excitation", default="release", choices=sorted(EXCITATIONS),
                   help="excitation profile (default: release, the paper's test and the rig's; --head-offset says "
                        "whose)")
    p.add_argument("--amplitude", type=options.checked(options.number(), _release("amplitude_m")), default=0.02,
                   metavar="M",
                   help="release test: preload of the frame, m (default 0.02)")
    p.add_argument("--hold", type=options.checked(options.number(), _release("hold_s")), default=2.0, metavar="S",
                   help="release test: hold at the preload before the release, s (default 2; with no approach, 0 "
                        "starts the recording at the release)")
    p.add_argument("--head-offset", type=options.checked(head_offset, _release("head_offset")), default=1.0,
                   metavar="FRACTION",
                   help="release test: where the pan head is held before the release, as a fraction of the preload: "
                        "rig (1, the default: the head follows the frame, as the rig's shaker leaves it), paper (0: "
                        "the head at its equilibrium, the paper's test) or any fraction between; a simulated head "
                        "holder does it (the rig's shaker holds the frame alone)")
    p.add_argument("--approach", type=options.checked(options.number(), _approach), default=None, metavar="S",
                   help="release test: the smooth approach from rest to the preload first, s (default 0: the "
                        f"recording starts during the hold; {DEFAULT_APPROACH_S:g} with several releases, each "
                        "brought back to the preload so)")
    p.add_argument("--releases", type=options.checked(options.number(1, integer=True), _releases), default=1,
                   metavar="K",
                   help="release test: releases in the test (default 1); each is approached, held and released, "
                        "and all but the last followed by --settle; the test is judged on all of them together")
    p.add_argument("--settle", type=options.number(0.0, MAX_SETTLE_S, above=True), default=DEFAULT_SETTLE_S,
                   metavar="S",
                   help=f"release test of several releases: the frame left free after each release but the last, s "
                        f"(default {DEFAULT_SETTLE_S:g}; at least as long as the model's response takes to die out, "
                        "and 2 s of rest)")
    p.add_argument("--set", dest="excitation_option", action="append", metavar="NAME=VALUE",
                   type=options.checked(str, _excitation_option),
                   help="other excitation options, e.g. --set peak_force_n=40 --set width_s=0.02 (impulse); "
                        "force_n, at_s, on_s (step); force_amplitude_n, f0_hz, f1_hz, sweep_s (chirp); "
                        "force_amplitude_n, frequency_hz, dwell_s (sine)")
    p.add_argument("--duration", type=options.checked(options.number(), _config("duration_s")), default=75.0,
                   metavar="S", help="recording length, s (default 75; with several releases the whole test's, the "
                                     "last release followed by what is left of it)")
    p.add_argument("--rate", type=options.checked(options.number(), _config("rate_hz")), default=1000.0,
                   metavar="HZ", help="sample rate, Hz (default 1000)")
    p.add_argument("--noise", type=options.checked(options.number(), _sensor("noise")), default=0.0, metavar="MPS2",
                   help="white noise per sample and axis, m/s^2 standard deviation (default 0)")
    p.add_argument("--bias", type=options.number(), nargs=3, metavar=("X", "Y", "Z"),
                   help="sensor bias per axis, m/s^2")
    p.add_argument("--range-g", type=options.checked(options.number(), _sensor("range_mps2", in_g=True)),
                   default=16.0, metavar="G", help="sensor full scale, g (default 16)")
    p.add_argument("--resolution", type=options.checked(options.number(), _sensor("resolution_mps2")), default=0.0,
                   metavar="MPS2",
                   help="sensor resolution (LSB), m/s^2 (default 0: none)")
    for role in ("frame", "head"):
        p.add_argument(f"--{role}-sensor", action="append", metavar="KEY=VALUE",
                       type=options.checked(str, _sensor_option),
                       help=f"the {role} accelerometer as a driver of its own gives it (repeatable): rate_hz (its "
                            "rate; default --rate), clock_ppm (its clock's rate error), offset_s (its first sample "
                            "after the recording's start), jitter_s (its stamps off by up to this, uniformly), "
                            "delay_s (its stamps this late), mount (+x, -z, rpy:ROLL,PITCH,YAW radians, "
                            "quat:QX,QY,QZ,QW: the rotation from its frame to the pantograph's). Either given: each "
                            "accelerometer samples on its own clock (the other at --rate, no error)")
    p.add_argument("--seed", type=options.checked(options.number(integer=True), _config("seed")), default=0,
                   help="noise seed; the same seed gives the same bag")
    p.add_argument("--test-variation", type=options.checked(options.number(), _variation), default=0.0,
                   metavar="FRACTION",
                   help="test-to-test variation of the unit: c_p, k_p, k_s and m_s each multiplied by 1 + FRACTION "
                        "N(0, 1) before the faults (relative 1-sigma; default 0; 0.003 is a typical rig's)")
    p.add_argument("--variation-seed", type=options.checked(options.number(integer=True),
                                                             lambda seed: _variation(seed=int(seed))),
                   default=None, metavar="N",
                   help="seed of the test-to-test variation (default: --seed)")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage (default mcap)")
    p.add_argument("--test-id", default="sim-0001", type=options.checked(str, _test_id),
                   help="test id in the test events (default sim-0001)")
    p.add_argument("--unit-id", metavar="ID", type=options.unit_id,
                   help="the pantograph's serial in the test events (default: none)")
    p.add_argument("--start", metavar="TIME", type=options.checked(str, start_ns),
                   help="the first sample's stamp: ISO 8601 (UTC unless an offset is given) or seconds since the "
                        "epoch (default 2025-12-06T05:46:40Z, a fixed instant: the same seed gives the same bag)")
    p.add_argument("--no-events", action="store_true",
                   help="leave out the test events (as a bag from another rig would)")
    p.set_defaults(func=cmd_simulate)
