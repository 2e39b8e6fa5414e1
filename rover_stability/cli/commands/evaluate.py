"""``rover-stability evaluate BAG [BAG ...] --out DIR``: offline, no DDS.

One bag (a bag directory or its .mcap) without --jobs/--scheduler: DIR/outputs and
DIR/outputs.csv, as before. Several bags, a directory of bags, or --jobs/--scheduler: the fleet
(rover_stability/tools/fleet.py): DIR/<bag name>/ per bag and DIR/fleet.csv.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rover_stability.cli.main import register

DESCRIPTION = (
    "Run the stability pipeline offline (no DDS) over input bags' /joint_states, /imu/data and "
    "/terrain with the node's configuration (config/stability_monitor.yaml). One BAG: DIR/outputs "
    "(MCAP rosbag2 bag of the /stability/* topics, as the node publishes them) and DIR/outputs.csv "
    "(the results table); DIR must not exist. Several BAGs, a directory of bags, --jobs or "
    "--scheduler: each bag into DIR/<bag name>/ and DIR/fleet.csv with one row per bag (a failing "
    "bag is listed with its error); a progress bar on a terminal."
)


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", nargs="*", type=Path, metavar="BAG",
                        help="input bag (rosbag2 MCAP directory or its .mcap), or a directory of bags")
    parser.add_argument("--out", type=Path, metavar="DIR", help="output directory")
    parser.add_argument("--convention", choices=("physical", "thesis"), default=None,
                        help="dynamics convention (default: the params file's, physical)")
    parser.add_argument("--params-file", type=Path, default=None, metavar="YAML",
                        help="node params file (default: the installed config/stability_monitor.yaml)")
    parser.add_argument("--no-bag", action="store_true", help="write only the CSV, no outputs bag")
    parser.add_argument("--sensitivity", action="store_true",
                        help="append the dmargin_d_<joint> columns to the CSV (the margin's sensitivity to the "
                             "eight reconfigurable joints, m/rad; docs/advisor.md); one bag")
    parser.add_argument("--method", choices=("batch", "cycle"), default="batch",
                        help="batch (default: the whole bag at once) or cycle (the node's per-cycle "
                             "pipeline); the same results")
    parser.add_argument("--jobs", type=int, default=None, metavar="N",
                        help="fleet: N worker processes (default: the cores available)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="fleet: run one task per bag on this Dask scheduler (e.g. tcp://host:8786)")


def _fleet(args: argparse.Namespace) -> bool:
    from rover_stability.tools.fleet import _is_bag

    if len(args.bag) > 1 or args.jobs is not None or args.scheduler:
        return True
    p = args.bag[0]
    p = p.parent if p.is_file() and p.suffix == ".mcap" else p
    # a directory of bags; anything else is one bag (and evaluate reports what is wrong with it)
    return p.is_dir() and not _is_bag(p) and any(c.is_dir() and _is_bag(c) for c in p.iterdir())


def _run_fleet(args: argparse.Namespace, prog: str) -> int:
    from rover_stability.tools.fleet import (
        FleetError,
        FleetOptions,
        Progress,
        collect_bags,
        evaluate_fleet,
    )

    try:
        bags = collect_bags(args.bag)
        opts = FleetOptions(convention=args.convention, params_file=args.params_file, no_bag=args.no_bag,
                            method=args.method)
        result = evaluate_fleet(args.bag, args.out, jobs=args.jobs, scheduler=args.scheduler, options=opts,
                                progress=Progress(len(bags)))
    except (FleetError, OSError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - e.g. the scheduler cannot be reached
        print(f"{prog}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    n = len(result.rows)
    rate = result.cycles / max(result.elapsed, 1e-9)
    print(f"{n} bags, {result.cycles} cycles in {result.elapsed:.2f} s ({rate:.0f} cycles/s) on {result.workers}")
    for row in result.failed:
        print(f"{prog}: {row['bag']}: {row['error']}", file=sys.stderr)
    print(f"wrote {args.out}/fleet.csv ({n} rows, {len(result.failed)} failed)")
    return 1 if result.failed else 0


@register("evaluate", help="evaluate input bags offline into outputs bags and CSVs",
          arguments=_arguments, description=DESCRIPTION)
def run(args: argparse.Namespace) -> int:
    from rover_stability.bag.bag_io import BagError
    from rover_stability.tools.evaluate import evaluate_bag

    prog = "rover-stability evaluate"
    if not args.bag or args.out is None:
        print(f"{prog}: error: BAG and --out DIR are required", file=sys.stderr)
        return 2
    if args.jobs is not None and args.scheduler:
        print(f"{prog}: error: give --jobs or --scheduler, not both", file=sys.stderr)
        return 2
    if _fleet(args):
        if args.sensitivity:
            print(f"{prog}: error: --sensitivity evaluates one bag (the fleet does not run it)", file=sys.stderr)
            return 2
        return _run_fleet(args, prog)
    try:
        ev, counts = evaluate_bag(args.bag[0], args.out, convention=args.convention, params_file=args.params_file,
                                  no_bag=args.no_bag, sensitivity=args.sensitivity,
                                  method=args.method)
    except (BagError, ValueError, OSError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    n = len(ev.cycles)
    levels = ", ".join(f"{k} {v}" for k, v in sorted(ev.levels().items()))
    inputs = ", ".join(f"{ev.inputs.topics[k]} {c}" for k, c in ev.inputs.counts.items())
    print(f"{ev.inputs.path}: {inputs}")
    print(f"{n} cycles ({levels}) in {ev.elapsed:.2f} s ({n / max(ev.elapsed, 1e-9):.0f} cycles/s, "
          f"{ev.method}), convention {ev.convention}")
    what = f"{args.out}/outputs.csv" if args.no_bag else (
        f"{args.out}/outputs ({sum(counts.values())} messages) and {args.out}/outputs.csv")
    print(f"wrote {what}")
    return 0
