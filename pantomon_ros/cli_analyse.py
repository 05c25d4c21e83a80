"""``pantomon analyse``: judge recorded release tests offline."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pantomon_core.analysis import DISCREPANCY_THRESHOLD_PERCENT, PAIR_COUNT
from pantomon_core.params import PantographParams, load_params
from pantomon_core.topics import FRAME_ACCEL_TOPIC, HEAD_ACCEL_TOPIC


def cmd_analyse(args: argparse.Namespace) -> int:
    from pantomon_core.bag_analysis import analyse_bag
    from pantomon_core.errors import BagError

    params = load_params(args.params) if args.params else PantographParams()
    failed = 0
    for i, bag in enumerate(args.bags):
        try:
            result = analyse_bag(bag, params, args.frame_topic, args.head_topic)
        except BagError as exc:
            print(f"pantomon analyse: error: {' '.join(str(exc).split())}", file=sys.stderr)
            failed += 1
            continue
        if args.json:
            print(json.dumps(result.as_dict(), allow_nan=False, default=float))
        else:
            d = result.as_dict()
            print(f"{bag}: {result.verdict} — {result.reason}")
            for name in ("frame", "head"):
                if name in d["dofs"]:
                    disc = d["dofs"][name]["discrepancy_percent"]
                    print(f"  {name}: {len(d['dofs'][name]['reference_points'])} reference points; discrepancy "
                          f"of pairs: {', '.join(f'{x:.1f}%' for x in disc[:6])}")
            for k, m in enumerate(d["frequency_shift"], 1):
                print(f"  mode {k}: f_d {m['damped_frequency_hz']:.4f} Hz (healthy "
                      f"{m['reference_damped_frequency_hz']:.4f}), shift {m['shift_percent']:+.2f} %, "
                      f"zeta {m['damping_ratio']:.4f}")
        if args.plot:
            from pantomon_core.plots import plot_analysis

            out = Path(args.plot)
            if len(args.bags) > 1:
                out = out.with_name(f"{out.stem}_{i}{out.suffix or '.png'}")
            plot_analysis(result, out, title=str(bag))
    return 2 if failed else 0


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "analyse", help="judge recorded release tests (phase-plot indices and frequency shift)",
        description="Reconstruct displacement and velocity of both DOFs from the two accelerometer topics of "
                    "each bag, find the zero-velocity reference points (A, B, ... frame; alpha, beta, ... pan "
                    "head), and compare the distances of the pairs A-B, C-D, ... with the healthy model's "
                    "response to the same test; also identify the damped frequencies (the frequency-shift "
                    f"method). Verdict: FAULTY if a discrepancy of the first {PAIR_COUNT} pairs of either DOF "
                    f"exceeds {DISCREPANCY_THRESHOLD_PERCENT:g} %, HEALTHY otherwise, UNKNOWN (with the "
                    "reason) when the data cannot support a judgement. Exit code 0 when every bag was judged, "
                    "2 when a bag could not be read.")
    p.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 bag directories (mcap or sqlite3)")
    p.add_argument("--params", metavar="FILE", help="healthy model parameters (YAML/JSON); default: the paper's")
    p.add_argument("--frame-topic", default=FRAME_ACCEL_TOPIC, help=f"frame Imu topic (default {FRAME_ACCEL_TOPIC})")
    p.add_argument("--head-topic", default=HEAD_ACCEL_TOPIC, help=f"pan-head Imu topic (default {HEAD_ACCEL_TOPIC})")
    p.add_argument("--json", action="store_true", help="one JSON object per bag per line")
    p.add_argument("--plot", metavar="PNG", help="draw time histories and phase plots (one PNG per bag)")
    p.set_defaults(func=cmd_analyse)
