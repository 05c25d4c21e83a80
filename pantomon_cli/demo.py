"""``pantomon demo``: the whole live graph with the simulated plant, a healthy test and a faulty one.

Starts plant_sim, exciter, phase_space and health_judge, each in its own process as on a rig (DDS on this host,
a domain id of the demo's own), on the plant's simulated clock faster than real time; runs a release test on the
healthy plant, injects the fault into the running plant (its ``faults`` parameter) and runs a second test; prints
both verdicts; records each test into its own bag (``pantomon_core.io.recorder.Recorder``, the recorder of
``pantomon record``) and draws each test's phase-plot figure (``pantomon_core.report.plots.plot_analysis``).

rclpy is imported only when the verb runs.
"""

from __future__ import annotations

import argparse
import contextlib
import multiprocessing
import shutil
import sys
import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pantomon_cli import options
from pantomon_core.errors import EXIT_ERROR, EXIT_FAILED, EXIT_OK, PantomonError
from pantomon_core.model.faults import Fault
from pantomon_core.report.text import fault_text

DEFAULT_FAULT = "dashpot_leak=0.9"
MAX_TIMEOUT_S = 86400.0
"""The longest wait the demo takes for one step (a day)."""
MAX_DOMAIN_ID = 232
"""The highest ROS 2 domain id (ports computed from it stay within the UDP range)."""
HEALTH_ENTRIES = ("plant_sim:", "exciter: shaker tests", "phase_space: phase", "health_judge: inputs")
"""The diagnostics entries whose counts the demo checks at its end (samples lost, the plant's safety releases)."""


def _in_range(node: str, name: str) -> Any:
    """The node's parameter's own range (``pantomon_ros.parameters``), as an argument type."""

    def parse(text: str) -> float:
        from pantomon_ros.parameters import table

        p = table(node)[name]
        return options.number(p.low, p.high)(text)

    parse.__name__ = "number"
    return parse


def plot_test(result: Any, verdict: dict[str, Any], out: Path, title: str) -> Path:
    """The test's phase-plot figure from ``pantomon analyse`` of its bag (``result``, an ``AnalysisResult``: its
    phase analysis, no second one), titled with the live verdict."""
    from pantomon_core.method.analysis import PhaseAnalysis
    from pantomon_core.report.plots import plot_phase

    headline = f"live verdict {verdict['verdict']}: {verdict['reason']}"
    if result.reconstruction is None or result.reference is None:
        return plot_phase(None, out, title, f"{headline} (no phase plot: {result.reason})")
    return plot_phase(PhaseAnalysis(result.reconstruction, result.reference, result.dofs), out, title, headline)


def _report(label: str, test_id: str, verdict: dict[str, Any], firm: dict[str, Any] | None,
            firm_before_end_s: float | None) -> None:
    decided = verdict.get("decided_after_s")
    when = f"decided after {decided:.1f} s of response" if decided is not None else "not decided"
    after = verdict.get("analysis_s")
    latency = f"; verdict {after:.2f} s after the test's end reached the judge" if after is not None else ""
    print(f"{label:>8}: {verdict['verdict']:<8} {fault_text(verdict.get('fault'))}  (test {test_id}; {when}"
          f"{latency})", flush=True)
    print(f"{'':>10}{verdict['reason']}", flush=True)
    if firm is not None and firm_before_end_s is not None:
        print(f"{'':>10}live, during the test: {firm['verdict']} {fault_text(firm.get('fault'))} firm after "
              f"{firm['decided_after_s']:.1f} s of response, published {firm_before_end_s:.1f} s before the "
              "test's end", flush=True)


def cmd_demo(args: argparse.Namespace) -> int:
    options.require_ros("demo")
    from pantomon_core.io.recorder import Recorder
    from pantomon_core.live.heap import reuse_freed_memory, single_threaded_blas
    from pantomon_ros.errors import RigError
    from pantomon_ros.graph.client import RigClient
    from pantomon_ros.graph.dds import default_domain_id
    from pantomon_ros.graph.processes import Rig, RigConfig

    options.baseline(args.baseline)  # a file the judge would refuse is refused before the graph starts
    faults = args.fault or [DEFAULT_FAULT]
    for spec in faults:
        fault = Fault.parse(spec)
        if str(fault.kind.value) in ("hinge_friction", "head_free_play"):
            raise PantomonError(f"--fault {spec}: nonlinear faults are not simulated live; use `pantomon simulate`")
    out = Path(args.out)
    bags_dir = out / "bags"
    for old in (bags_dir, out / "logs"):
        if old.exists():
            shutil.rmtree(old)
    out.mkdir(parents=True, exist_ok=True)
    domain = args.domain_id if args.domain_id is not None else default_domain_id()
    # the nodes take the chosen stream; the demo's recorder takes the batched one (the plant publishes it too),
    # written to the bags as the Imu records it carries, so that recording costs little at 10x real time
    config = RigConfig(rate_hz=args.rate, time_scale=args.time_scale, stream=args.stream, also_batch=True,
                       duration_s=args.duration, faults=(), baseline_file=args.baseline or "")
    print(f"pantomon demo: the live graph (plant_sim, exciter, phase_space, health_judge; a process each) on ROS "
          f"domain {domain}, localhost only; {args.rate:g} Hz {args.stream} accelerometers, simulated clock at up to "
          f"{args.time_scale:g}x real time", flush=True)
    rig = Rig(config, domain_id=domain, log_dir=out / "logs")
    recorder = Recorder(bags_dir, split_per_test=True, linger_s=0.5)
    client: Any = None
    results: list[tuple[str, str, dict[str, Any]]] = []
    health: dict[str, int] = {}
    started = time.monotonic()
    # each test's bag is judged offline (and its figure drawn) in a worker as soon as the bag is closed, while the
    # graph goes on with the next test or shuts down
    single_threaded_blas()  # the offline worker's numpy: its BLAS threads would spin on the graph's cores
    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),  # no fork of DDS
                               initializer=reuse_freed_memory)  # it reads bags as `pantomon analyse` does
    pending: list[tuple[OfflineJob, Future[dict[str, Any]]]] = []
    expected = Fault.parse(faults[0]).kind.value if len(faults) == 1 else None
    try:
        rig.start_all()
        if args.console:  # the operator's console beside the graph, its page up while the demo runs
            rig.start("console", port=args.console_port)
        client = RigClient(domain, use_sim_time=True, recorder=recorder, stream="batch", keep_commands=False)
        client.wait_ready(timeout_s=args.timeout)
        if args.console:
            print(f"the operator's console: {_console_url(client, rig, args.timeout)} (open it in a browser on "
                  "this computer; it is up while the demo runs)", flush=True)
        for label, plant_faults in (("healthy", []), ("faulty", faults)):
            if plant_faults:
                client.set_faults(plant_faults)
                print(f"injected into the running plant: {', '.join(plant_faults)}", flush=True)
            test_id = client.start_test(timeout_s=args.timeout)
            print(f"{label} test {test_id} running ({args.duration:g} s after the release) ...", flush=True)
            client.wait_for(lambda tid=test_id: {"end", "abort"} & set(client.events_of(tid)), args.timeout,
                            f"the end of test {test_id}")
            ended = time.monotonic()
            verdict = client.wait_verdict(test_id, args.timeout)
            firm_at = client.firm_seen.get(test_id)
            end_at = client.event_seen.get((test_id, "end"), ended)
            _report(label, test_id, verdict, client.firm_verdict_of(test_id),
                    None if firm_at is None else end_at - firm_at)
            results.append((label, test_id, verdict))
            bag = client.wait_for(lambda tid=test_id: recorder.closed_bag(tid), 10.0, f"the bag of {test_id}").path
            job = OfflineJob(label, test_id, verdict, bag, out, expected if label == "faulty" else None)
            pending.append((job, pool.submit(offline_check, job)))
            dead = rig.dead()
            if dead:
                raise RigError(f"node(s) {', '.join(dead)} stopped; see {out / 'logs'}")
        heard_from = time.monotonic()  # every node's diagnostics once more (at least one a second)
        with contextlib.suppress(RigError):
            client.wait_for(lambda: all(client.statuses(entry, heard_from) for entry in HEALTH_ENTRIES), 3.0,
                            "the nodes' diagnostics")
        health = client.graph_health()
    except RigError as exc:
        print(f"pantomon demo: error: {exc}", file=sys.stderr)
        pool.shutdown(cancel_futures=True)
        return EXIT_ERROR
    finally:
        if client is not None:
            with contextlib.suppress(Exception):
                client.close()
        recorder.close()
        codes = rig.close()
    print(f"live graph done in {time.monotonic() - started:.1f} s (nodes exited with {codes})", flush=True)
    lost = {k.removesuffix("_lost"): v for k, v in health.items() if k.endswith("_lost")}
    print(f"graph: the plant published {health['published']} samples per accelerometer; samples lost: "
          + ", ".join(f"{node} {n}" for node, n in lost.items())
          + f"; shaker released by the command timeout {health['safety_releases']} time(s)", flush=True)
    failures = [f"{node} lost {n} sample(s)" for node, n in lost.items() if n != 0]
    if health["safety_releases"] != 0:
        failures.append(f"the plant's command timeout released the shaker {health['safety_releases']} time(s)")
    with pool:
        for _job, future in pending:
            offline = future.result()
            print(offline["line"], flush=True)
            failures += offline["failures"]
    for why in failures:
        print(f"pantomon demo: {why}", file=sys.stderr, flush=True)
    return EXIT_FAILED if failures else EXIT_OK


def _console_url(client: Any, rig: Any, timeout_s: float) -> str:
    """The console's page, from its /diagnostics; RigError with its last words if it did not start."""
    from pantomon_ros.errors import RigError

    found = client.wait_for(lambda: client.newest_values("console: page").get("url") or "console" in rig.dead(),
                            timeout_s, "the console's page")
    if found is True:
        said = [line for line in rig.procs["console"].output().splitlines() if line.strip()]
        raise RigError(f"the console did not start: {said[-1] if said else 'no output'}")
    return str(found)


@dataclass(frozen=True)
class OfflineJob:
    """One live test to check against its bag: its label (healthy, faulty), id, live verdict, bag and the demo's
    output directory."""

    label: str
    test_id: str
    verdict: dict[str, Any]
    bag: Path | None
    out: Path
    expected_fault: str | None = None


def offline_check(job: OfflineJob) -> dict[str, Any]:
    """In a worker: ``pantomon analyse`` of the test's bag and its figure; the line to print and what failed (a test
    aborted, UNKNOWN, wrongly judged, or judged otherwise than from its bag)."""
    live = job.verdict
    failures = []
    if live["verdict"] == "UNKNOWN":
        failures.append(f"the {job.label} test was judged UNKNOWN: {live['reason']}")
    elif job.label == "healthy" and live["verdict"] != "HEALTHY":
        failures.append(f"the healthy pantograph was judged {live['verdict']}: {live['reason']}")
    elif job.label == "faulty" and live["verdict"] not in ("DEGRADED", "FAULTY"):
        failures.append(f"the faulty pantograph was judged {live['verdict']}: {live['reason']}")
    elif job.expected_fault is not None and _fault_type(live) != job.expected_fault:
        failures.append(f"the faulty pantograph's fault was found as {_fault_type(live)}, not {job.expected_fault}")
    if job.bag is None:
        return {"line": f"{job.label}: no bag recorded", "failures": [*failures, f"no bag of the {job.label} test"]}
    analysed = _analyse(job.bag)
    offline: dict[str, Any] = analysed.as_dict() if not isinstance(analysed, dict) else analysed
    figure = (plot_test(analysed, live, job.out / f"{job.label}.png", f"{job.label} test {job.test_id}")
              if not isinstance(analysed, dict) else None)
    same = (offline.get("verdict") == live["verdict"] and _fault_type(offline) == _fault_type(live)
            and offline.get("decided_after_s") == live.get("decided_after_s"))
    if not same:
        failures.append(f"the {job.label} test's bag is judged otherwise: {offline.get('verdict')} "
                        f"{fault_text(offline.get('fault'))} ({offline.get('reason')})")
    agreement = "the same as live" if same else f"DIFFERS from live: {offline.get('reason')}"
    return {"line": f"{job.label}: bag {job.bag}, figure {figure or '(none: the bag is unreadable)'}; "
                    "`pantomon analyse` of the bag: "
                    f"{offline.get('verdict')} {fault_text(offline.get('fault'))} ({agreement})",
            "failures": failures}


def _fault_type(verdict: dict[str, Any]) -> str | None:
    fault = verdict.get("fault")
    return str(fault.get("type")) if isinstance(fault, dict) else None


def _analyse(bag: Path) -> Any:
    """``pantomon analyse`` of a bag: its ``AnalysisResult``, or the JSON of an error when the bag is unreadable."""
    from pantomon_core.errors import BagError
    from pantomon_core.method.pipeline import analyse_bag

    try:
        return analyse_bag(bag)
    except BagError as exc:
        return {"verdict": "ERROR", "reason": str(exc), "fault": None}


def add_parser(sub: argparse._SubParsersAction, help: str) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "demo", help=help,
        description="Start the whole graph (plant_sim, exciter, phase_space, health_judge), each node in its own "
                    "process, with DDS kept on this host in a domain of the demo's own; run a release test on the "
                    "healthy simulated plant, inject the fault into the running plant and run a second test; print "
                    "both verdicts (verdict, fault type, severity and its uncertainty); write each test's bag "
                    "(OUT/bags/<test id>, readable by `pantomon analyse`, `ros2 bag`, Foxglove) and its phase-plot "
                    "figure (OUT/healthy.png, OUT/faulty.png). The simulated clock runs faster than real time. "
                    "Exit code 0 when both tests were judged right, live as from their bags, with no sample lost; 1 "
                    "when a test was aborted, judged UNKNOWN or wrongly, or otherwise than from its bag, or a node "
                    "lost samples; 2 when the graph failed (logs in OUT/logs) or an option was refused; 130 when "
                    "interrupted (Ctrl-C).")
    p.add_argument("--fault", action="append", metavar="KIND=SEVERITY", type=options.fault_spec,
                   help=f"the fault of the second test (repeatable; default {DEFAULT_FAULT}): dashpot_leak, "
                        "principal_spring_loss, head_spring_loss (fractions), head_mass_change (signed fraction)")
    p.add_argument("--out", default="out/demo", metavar="DIR", type=options.output_dir(create_parents=True),
                   help="where bags, figures and logs go (default out/demo)")
    p.add_argument("--time-scale", type=_in_range("plant_sim", "time_scale"), default=10.0, metavar="X",
                   help="simulated seconds per real second, at most (default 10)")
    p.add_argument("--rate", type=_in_range("plant_sim", "rate_hz"), default=500.0, metavar="HZ",
                   help="accelerometer sample rate (default 500)")
    p.add_argument("--stream", choices=("imu", "batch"), default="batch",
                   help="what the nodes take: the batched accelerometer stream (default: blocks of samples per "
                        "message, for a rig at 10x real time) or sensor_msgs/Imu per sample (what a real driver "
                        "publishes; at 10x real time that is 5000 messages a second per topic); the bags hold "
                        "sensor_msgs/Imu either way")
    p.add_argument("--duration", type=_in_range("exciter", "duration_s"), default=75.0, metavar="S",
                   help="recorded response after each release, s (default 75, the paper's: even the damaged "
                        "response dies out, so the reconstruction of the phase plots holds)")
    p.add_argument("--baseline", metavar="FILE", type=options.input_file,
                   help="baseline file for the judge (default: the model's)")
    p.add_argument("--domain-id", type=options.number(0, MAX_DOMAIN_ID, integer=True), default=None, metavar="N",
                   help="ROS domain id of the demo's graph (default: PANTOMON_DOMAIN_ID, else derived from the "
                        "process id)")
    p.add_argument("--console", action="store_true",
                   help="also run the operator's console: its live page's address is printed (a browser on this "
                        "computer shows the tests, the verdicts and the phase plots as they happen)")
    p.add_argument("--console-port", type=options.number(0, 65535, integer=True), default=8080, metavar="PORT",
                   help="the console's port (default 8080; 0: any free port)")
    p.add_argument("--timeout", type=options.number(0, MAX_TIMEOUT_S, above=True), default=180.0, metavar="S",
                   help="longest wait for any step (discovery, a test, a verdict), s (default 180)")
    p.set_defaults(func=cmd_demo)
