"""``rover-stability evaluate BAG --out DIR [--convention physical|thesis]``: offline, no DDS."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rover_stability.cli.main import register

DESCRIPTION = (
    "Run the stability pipeline offline (no DDS) over an input bag's /joint_states, /imu/data and "
    "/terrain with the node's configuration (config/stability_monitor.yaml), and write DIR/outputs "
    "(MCAP rosbag2 bag of the /stability/* topics, as the node publishes them) and DIR/outputs.csv "
    "(the results table). DIR must not exist."
)


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", nargs="?", type=Path, metavar="BAG", help="input bag (rosbag2 MCAP directory)")
    parser.add_argument("--out", type=Path, metavar="DIR", help="output directory (must not exist)")
    parser.add_argument("--convention", choices=("physical", "thesis"), default=None,
                        help="dynamics convention (default: the params file's, physical)")
    parser.add_argument("--params-file", type=Path, default=None, metavar="YAML",
                        help="node params file (default: the installed config/stability_monitor.yaml)")


@register("evaluate", help="evaluate an input bag offline into an outputs bag and a CSV",
          arguments=_arguments, description=DESCRIPTION)
def run(args: argparse.Namespace) -> int:
    from rover_stability.bag.bag_io import BagError
    from rover_stability.tools.evaluate import evaluate_bag

    prog = "rover-stability evaluate"
    if args.bag is None or args.out is None:
        print(f"{prog}: error: BAG and --out DIR are required", file=sys.stderr)
        return 2
    try:
        ev, counts = evaluate_bag(args.bag, args.out, args.convention, args.params_file)
    except (BagError, ValueError, OSError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    n = len(ev.cycles)
    levels = ", ".join(f"{k} {v}" for k, v in sorted(ev.levels().items()))
    inputs = ", ".join(f"{ev.inputs.topics[k]} {c}" for k, c in ev.inputs.counts.items())
    print(f"{ev.inputs.path}: {inputs}")
    print(f"{n} cycles ({levels}) in {ev.elapsed:.2f} s ({n / max(ev.elapsed, 1e-9):.0f} cycles/s), "
          f"convention {ev.convention}")
    print(f"wrote {args.out}/outputs ({sum(counts.values())} messages) and {args.out}/outputs.csv")
    return 0
