"""``rover-stability scenarios``: the thesis scenarios as rosbag2 MCAP input bags."""
from __future__ import annotations

import argparse
import sys
import time

from rover_stability.cli.main import register


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="bags/thesis",
                        help="output folder, must not exist unless --force (default: bags/thesis)")
    parser.add_argument("--rate", type=float, default=None, metavar="HZ",
                        help="sample rate of every topic (default: 20 Hz, the committed bags)")
    parser.add_argument("--only", action="append", metavar="caseNN_testK",
                        help="write only this scenario (repeatable)")
    parser.add_argument("--start", type=float, default=None, metavar="S",
                        help="keep samples from this scenario time on (s; the clock is kept)")
    parser.add_argument("--end", type=float, default=None, metavar="S",
                        help="keep samples up to this scenario time (s)")
    parser.add_argument("--force", action="store_true", help="replace an existing output folder")
    parser.add_argument("--list", action="store_true", help="list the scenarios and exit")


@register("scenarios", help="write the thesis scenarios as rosbag2 MCAP input bags",
          arguments=_arguments,
          description="Write every thesis scenario (10 menu cases x 3 tests) as a rosbag2 MCAP bag "
                      "with /joint_states, /imu/data and /terrain, plus index.yaml.")
def run(args: argparse.Namespace) -> int:
    from rover_stability.bag.bag_io import BagError
    from rover_stability.bag.thesis_bags import DEFAULT_RATE_HZ, generate_bags
    from rover_stability.scenarios.thesis_scenarios import list_scenarios

    if args.list:
        for s in list_scenarios():
            ex = f"Example {s.example}" if s.example else "-"
            print(f"{s.name}  {ex:10s} vv={s.vv:g}  Conf_{s.conf_start}->Conf_{s.conf_end}  {s.title}")
        return 0
    rate = DEFAULT_RATE_HZ if args.rate is None else args.rate
    start = time.perf_counter()
    try:
        entries = generate_bags(args.out, rate_hz=rate, names=args.only, start=args.start, end=args.end,
                                replace=args.force, progress=lambda line: print(f"  {line}", flush=True))
    except (BagError, ValueError) as exc:
        print(f"rover-stability scenarios: error: {exc}", file=sys.stderr)
        return 1
    total = sum(sum(e["messages"].values()) for e in entries)
    print(f"wrote {len(entries)} bags ({total} messages, {rate:g} Hz) and index.yaml to {args.out} "
          f"in {time.perf_counter() - start:.1f} s")
    return 0
