"""The ``pantomon`` command: everything a user does on the rig computer without the ``ros2`` tool.

Each verb is a module of this package with ``add_parser(subparsers)``; building the parser imports none of the
numerical core, and the verbs that need ROS (``record``, ``demo``) import rclpy only when they run, so the offline
verbs work where rclpy is not installed.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from pantomon_core.errors import EXIT_ERROR, EXIT_INTERRUPTED, PantomonError

VERBS: dict[str, tuple[str, str]] = {
    "modal": ("pantomon_cli.modal", "modal analysis of the 2-DOF model (poles, frequencies, damping)"),
    "simulate": ("pantomon_cli.simulate", "simulate a shaker test and write it as a rosbag2 bag"),
    "analyse": ("pantomon_cli.analyse", "judge recorded release tests, many bags at once"),
    "baseline": ("pantomon_cli.baseline",
                 "build a baseline (healthy mean and spread) from healthy recordings or the model"),
    "report": ("pantomon_cli.report", "one self-contained HTML report of judged tests, for the depot's files"),
    "history": ("pantomon_cli.history", "a unit's tests from the fleet store in time order, its drift and its band"),
    "record": ("pantomon_cli.record", "record the rig's topics into a rosbag2 bag (Ctrl-C or SIGTERM to stop)"),
    "demo": ("pantomon_cli.demo", "run the live ROS 2 graph with the simulated plant: a healthy test and a faulty one"),
}
"""Each verb: the module that adds its arguments and runs it (``add_parser(subparsers, help)``), and its help line."""


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The command line; only the verb named in ``argv`` (all of them when ``argv`` is None) imports its module, so
    ``pantomon --help`` and each verb start without the others' imports."""
    parser = argparse.ArgumentParser(
        prog="pantomon",
        description="Pantograph suspension health from one shaker test: model, simulation, analysis and the "
                    "live ROS 2 rig. Units are SI throughout. `pantomon VERB --help` explains each verb.")
    from pantomon_core import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True)
    named = None if argv is None else next((a for a in argv if not a.startswith("-")), "")
    for verb, (module, help_line) in VERBS.items():
        if named is None or verb == named:
            importlib.import_module(module).add_parser(sub, help_line)
        else:
            sub.add_parser(verb, help=help_line)
    return parser


SINGLE_THREADED_BLAS = ("analyse", "baseline", "report")
"""The verbs that judge bags: numpy's BLAS runs single-threaded in them, set before numpy is imported (unless the
environment says otherwise; :func:`pantomon_core.live.heap.single_threaded_blas`). Their matrices are skinny
(thousands of rows, a few columns), where BLAS threads gain nothing and, with one worker process per core, only
contend for the cores: half the CPU time per bag. They also keep freed heap memory for reuse
(:func:`pantomon_core.live.heap.reuse_freed_memory`): a bag's chunks and the analysis's arrays then reuse the pages
of those before them instead of faulting in fresh ones."""


def main(argv: Sequence[str] | None = None) -> int:
    given = list(sys.argv[1:] if argv is None else argv)
    if next((a for a in given if not a.startswith("-")), "") in SINGLE_THREADED_BLAS and "numpy" not in sys.modules:
        from pantomon_core.live.heap import reuse_freed_memory, single_threaded_blas

        single_threaded_blas()
        reuse_freed_memory()
    args = build_parser(given).parse_args(argv)
    try:
        code: int = args.func(args)
    except PantomonError as exc:
        print(f"pantomon {args.verb}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"pantomon {args.verb}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return code


if __name__ == "__main__":
    sys.exit(main())
