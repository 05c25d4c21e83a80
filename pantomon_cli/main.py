"""The ``pantomon`` command: everything a user does on the rig computer without the ``ros2`` tool.

Each verb is a module of this package with ``add_parser(subparsers)``; building the parser imports none of the
numerical core, and the verbs that need ROS (``record``, ``demo``) import rclpy only when they run, so the offline
verbs work where rclpy is not installed.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import re
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from pantomon_core.errors import EXIT_BROKEN_PIPE, EXIT_ERROR, EXIT_INTERRUPTED, PantomonError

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
    "store": ("pantomon_cli.store_verb", "check a fleet store, or migrate it to this pantomon's schema"),
}
"""Each verb: the module that adds its arguments and runs it (``add_parser(subparsers, help)``), and its help line."""


class OneLineParser(argparse.ArgumentParser):
    """An argument parser that refuses a wrong command line in one line (``pantomon VERB: error: argument
    --rate: ...``, exit 2) instead of the usage and the error; ``--help`` shows the usage. The verbs' parsers are
    of this class too (``add_subparsers`` makes them of its parser's class). A negative number in scientific
    notation (``--bias -1e-3 0 0``) is a value, not an option."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def _print_message(self, message: str, file: Any = None) -> None:
        """As argparse prints, but a closed stdout is not swallowed: ``pantomon --help | head -1`` ends as every
        verb does (:data:`EXIT_BROKEN_PIPE`)."""
        if message:
            out = file or sys.stderr
            out.write(message)
            out.flush()

    def error(self, message: str) -> NoReturn:
        text = " ".join(message.split())
        if _USAGE_ERROR.search(text):
            text += f" (`{self.prog} --help` lists the options)"
        self.exit(EXIT_ERROR, f"{self.prog}: error: {text}\n")


_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-inf$")
_USAGE_ERROR = re.compile(r"unrecognized arguments|arguments are required|expected (one|at least one|\d+) argument")
"""An argparse error about the command line's shape (not a value's): it gets the pointer to ``--help``."""


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The command line; only the verb named in ``argv`` (all of them when ``argv`` is None) imports its module, so
    ``pantomon --help`` and each verb start without the others' imports."""
    parser = OneLineParser(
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


def _stdout_gone() -> int:
    """The reader of the output went away (``pantomon history X | head -1``): stop quietly, and keep the
    interpreter's last flush from failing again (what is still buffered goes nowhere)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no stdout to replace
        pass
    return EXIT_BROKEN_PIPE


def main(argv: Sequence[str] | None = None) -> int:
    given = list(sys.argv[1:] if argv is None else argv)
    if next((a for a in given if not a.startswith("-")), "") in SINGLE_THREADED_BLAS and "numpy" not in sys.modules:
        from pantomon_core.live.heap import reuse_freed_memory, single_threaded_blas

        single_threaded_blas()
        reuse_freed_memory()
    try:
        try:
            args = build_parser(given).parse_args(argv)
        except SystemExit as done:  # --help, --version, or a command line refused (one line, exit 2)
            return done.code if isinstance(done.code, int) else EXIT_ERROR
        return _run(args)
    except BrokenPipeError:
        return _stdout_gone()


def _run(args: argparse.Namespace) -> int:
    try:
        code: int = args.func(args)
        sys.stdout.flush()  # a reader gone before the last lines were written is found here, not at exit
    except PantomonError as exc:
        _error_line(f"pantomon {args.verb}: error: {' '.join(str(exc).split())}")
        return EXIT_ERROR
    except KeyboardInterrupt:
        _error_line(f"pantomon {args.verb}: interrupted")
        return EXIT_INTERRUPTED
    return code


def _error_line(text: str) -> None:
    with contextlib.suppress(BrokenPipeError, ValueError):  # no stderr to say it on: the exit code says it
        print(text, file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
