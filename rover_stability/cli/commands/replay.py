"""``rover-stability replay BAG [--rate R | --fast] [--with-node] [--record OUT]``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rover_stability.cli.main import register

DESCRIPTION = (
    "Publish an input bag's /joint_states, /imu/data and /terrain over DDS (RELIABLE) to a "
    "stability_monitor node, paced by the recorded log times (--rate R x real time) or with flow "
    "control (--fast: one time step, then wait for its /stability/margin); --with-node starts "
    "the node (sync_policy stamp) and stops it at the end; --record OUT records every "
    "/stability/* topic (markers included) and /diagnostics into the new MCAP bag OUT as they "
    "arrive (a complete chunk at least every 0.5 s, metadata.yaml at the end). Exits 1 if a cycle "
    "got no margin, 130/143 on SIGINT/SIGTERM (the recording is closed and readable); a replay "
    "killed outright leaves OUT without metadata.yaml: `rover-stability reindex OUT` recovers it."
)


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", nargs="?", type=Path, metavar="BAG", help="input bag (rosbag2 MCAP directory)")
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument("--rate", type=float, default=1.0, metavar="R", help="x real time (default 1)")
    pace.add_argument("--fast", action="store_true", help="flow control: next step when the margin arrived")
    parser.add_argument("--with-node", action="store_true", help="start a stability_monitor for the replay")
    parser.add_argument("--record", type=Path, default=None, metavar="OUT",
                        help="record the /stability/* topics and /diagnostics into this new bag directory")
    parser.add_argument("--params-file", type=Path, default=None, metavar="YAML",
                        help="params file of the started node (default: config/stability_monitor.yaml)")
    parser.add_argument("--convention", choices=("physical", "thesis"), default=None,
                        help="dynamics convention of the started node")
    parser.add_argument("--startup-timeout", type=float, default=60.0, metavar="S",
                        help="wait this long for the node to be matched (s)")


@register("replay", help="replay an input bag to a live stability_monitor and record its outputs",
          arguments=_arguments, description=DESCRIPTION)
def run(args: argparse.Namespace) -> int:
    from rover_stability.bag.bag_io import BagError
    from rover_stability.tools.replay import ReplayError, ReplayOptions, replay

    prog = "rover-stability replay"
    if args.bag is None:
        print(f"{prog}: error: BAG is required", file=sys.stderr)
        return 2
    opts = ReplayOptions(rate=args.rate, fast=args.fast, with_node=args.with_node, record=args.record,
                         params_file=args.params_file, convention=args.convention,
                         startup_timeout=args.startup_timeout)
    try:
        report = replay(args.bag, opts, log=lambda line: print(line, flush=True))
    except (BagError, ReplayError, ValueError, OSError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    for line in report.lines():
        print(line)
    if report.missing:
        print(f"{prog}: error: {len(report.missing)} of {report.cycles} cycles got no margin", file=sys.stderr)
    return report.exit_code
