"""``rover-stability advise BAG [BAG ...] --out DIR``: the configuration advisor over recordings
(rover_stability/tools/advise.py), offline, no DDS. One BAG: DIR/advice.csv; several: DIR/<bag
name>/advice.csv each."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rover_stability.cli.main import register

DESCRIPTION = (
    "Run the pipeline over each BAG (as evaluate does, with the node's configuration) and, for every "
    "known cycle, the configuration advisor: the joint configuration within the joint limits and "
    "--max-step of the current one that maximises the minimum edge margin on that cycle's terrain "
    "(docs/advisor.md). Writes DIR/advice.csv (one row per cycle: t, status, the recommended joints, "
    "the predicted roll and pitch, the current support and margin, the advised margin, the gain); with "
    "several BAGs DIR/<bag name>/advice.csv. DIR may exist."
)


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", nargs="*", type=Path, metavar="BAG", help="input bag (rosbag2 MCAP dir or .mcap)")
    parser.add_argument("--out", type=Path, metavar="DIR", help="output directory")
    parser.add_argument("--params-file", type=Path, default=None, metavar="YAML",
                        help="node params file (default: the installed config/stability_monitor.yaml)")
    parser.add_argument("--joints", nargs="+", default=None, metavar="JOINT",
                        help="the joints allowed to move (default: the eight reconfigurable joints)")
    parser.add_argument("--max-step", type=float, default=None, metavar="RAD",
                        help="largest change per joint (rad, default 0.2)")
    parser.add_argument("--stride", type=int, default=1, metavar="N",
                        help="advise on every N-th cycle only (default 1: every cycle)")
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help="several BAGs: N worker processes, one bag each (default 1)")


@register("advise", help="advise joint configurations that restore the margin, over recordings",
          arguments=_arguments, description=DESCRIPTION)
def run(args: argparse.Namespace) -> int:
    from rover_stability.tools.advise import (
        ADVICE_CSV,
        DEFAULT_MAX_STEP,
        RECONFIGURABLE_JOINTS,
        AdviceRequest,
        BagError,
        advise_many,
        advise_to,
    )

    if not args.bag or args.out is None:
        print("rover-stability advise: error: give BAG and --out DIR (see rover-stability advise --help)",
              file=sys.stderr)
        return 2
    request = AdviceRequest(joints=tuple(args.joints) if args.joints else RECONFIGURABLE_JOINTS,
                            max_step=DEFAULT_MAX_STEP if args.max_step is None else args.max_step)
    problem = request.problem()
    if problem:
        print(f"rover-stability advise: error: {problem}", file=sys.stderr)
        return 2
    kwargs = {"params_file": args.params_file, "request": request, "stride": args.stride}
    if len(args.bag) > 1:
        failed = 0
        for bag, cycles, improved, seconds, error in advise_many(args.bag, args.out, jobs=args.jobs, **kwargs):
            if error:
                failed += 1
                print(f"rover-stability advise: error: {bag}: {error}", file=sys.stderr)
            else:
                print(f"{bag}: {cycles} cycles advised ({improved} improved) in {seconds:.1f} s")
        return 1 if failed else 0
    try:
        result = advise_to(args.bag[0], args.out, **kwargs)
    except (BagError, ValueError, OSError) as exc:
        print(f"rover-stability advise: error: {args.bag[0]}: {exc}", file=sys.stderr)
        return 1
    improved = sum(s == "IMPROVED" for s in result.status)
    print(f"{args.bag[0]}: {len(result)} cycles advised ({improved} improved) in {result.elapsed:.1f} s; "
          f"{args.out / ADVICE_CSV}")
    return 0
