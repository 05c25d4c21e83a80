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

VERB_MODULES: tuple[str, ...] = ("pantomon_cli.modal", "pantomon_cli.simulate", "pantomon_cli.analyse",
                                 "pantomon_cli.baseline", "pantomon_cli.report", "pantomon_cli.record",
                                 "pantomon_cli.demo")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pantomon",
        description="Pantograph suspension health from one shaker test: model, simulation, analysis and the "
                    "live ROS 2 rig. Units are SI throughout.")
    from pantomon_core import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True)
    for module_name in VERB_MODULES:
        importlib.import_module(module_name).add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
