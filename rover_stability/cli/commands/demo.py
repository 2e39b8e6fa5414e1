"""``rover-stability demo``: Example 1 through the live node and offline, then a report
(``make main``; see rover_stability/demo.py)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rover_stability.cli.main import register


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("build/demo"), metavar="DIR",
                        help="demo output directory, removed first (default: build/demo)")
    parser.add_argument("--bag", type=Path, default=None, metavar="BAG",
                        help="input bag (default: bags/thesis/case04_test3, Example 1)")


@register("demo", help="replay Example 1 through a live node and offline, then write a report",
          arguments=_arguments,
          description="Replay the thesis's Example 1 bag (case 4, test 3) through a live "
                      "stability_monitor (--with-node --fast) into build/demo/recording, evaluate "
                      "it offline into build/demo/evaluate, compare the two and write the report "
                      "(build/demo/report).")
def run(args: argparse.Namespace) -> int:
    from rover_stability.bag.bag_io import BagError
    from rover_stability.tools.demo import TOLERANCE, run_demo
    from rover_stability.tools.replay import ReplayError

    prog = "rover-stability demo"
    try:
        result = run_demo(args.out, args.bag, log=lambda line: print(line, flush=True))
    except (BagError, ReplayError, RuntimeError, ValueError, OSError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    if result.summary is not None:
        print()
        print(result.summary.to_markdown(), end="")
        print()
        print(f"figures and summary.md: {result.report}/")
        for path in result.summary.figures.values():
            print(f"  {path}")
    print(f"recording (live node): {result.recording}/   offline evaluation: {result.evaluation}/")
    print("timings: " + ", ".join(f"{k} {v:.1f} s" for k, v in result.timings.items()))
    if not result.ok:
        worst = max(result.max_difference.values(), default=float("nan"))
        print(f"{prog}: error: the replay was incomplete or the node's outputs differ from evaluate's "
              f"(largest difference {worst:.3g} > {TOLERANCE:g})", file=sys.stderr)
        return 1
    return 0
