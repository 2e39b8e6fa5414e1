"""``rover-stability reindex BAG``: recover a recording whose writer died (bag/reindex.py)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rover_stability.cli.main import register

DESCRIPTION = (
    "Rebuild BAG/metadata.yaml from the bag's MCAP file, as `ros2 bag reindex` does (topics, "
    "types, message counts, offered QoS from the channels, start and duration), after its "
    "writer died (a `replay --record` killed, a crash): the MCAP is read up to its last complete "
    "chunk, the cut tail is dropped and the file gets its summary and footer back. rosbags' "
    "AnyReader, `report` and every bag reader then read BAG. A complete bag is left as is "
    "(only metadata.yaml is written). Run it once the recording process is gone: it rewrites the "
    "MCAP file of an unfinished bag."
)


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", nargs="?", type=Path, metavar="BAG", help="the bag directory (holding one .mcap)")


@register("reindex", help="recover a killed recording: rebuild its MCAP summary and metadata.yaml",
          arguments=_arguments, description=DESCRIPTION)
def run(args: argparse.Namespace) -> int:
    from rover_stability.bag.bag_io import BagError
    from rover_stability.bag.reindex import reindex

    prog = "rover-stability reindex"
    if args.bag is None:
        print(f"{prog}: error: BAG is required", file=sys.stderr)
        return 2
    try:
        report = reindex(args.bag)
    except (BagError, OSError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    for line in report.lines():
        print(line)
    return 0
