"""``rover-stability bench``: model, evaluate and node benchmarks (rover_stability/tools/bench/)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rover_stability.cli.main import register


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--short", action="store_true",
                        help="CI smoke run, ~15-20 s: every figure, few samples (0.5 s rate windows, a 1.5 s "
                             "memory run, a 30 s bag; default: 30 s windows, 10 min, the whole bag)")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the figures as JSON")
    parser.add_argument("--params-file", type=Path, default=None,
                        help="params file of the started node (default: config/stability_monitor.yaml)")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID of the run (default: the environment's if set and not 0, "
                             "else one from the process id)")
    parser.add_argument("--no-node", action="store_true", help="model figures only (node figures NaN)")
    parser.add_argument("--no-evaluate", action="store_true", help="skip the offline-evaluation figures (NaN)")
    parser.add_argument("--fleet", action="store_true",
                        help="add the fleet scaling: the 30 thesis bags with --jobs 1, --jobs 2 and on a "
                             "two-worker Dask cluster on 127.0.0.1")


@register("bench", help="benchmark the model (step, batch, reference recursion, Pinocchio) and the node",
          arguments=_arguments,
          description="Time RoverModel.step and evaluate on the thesis scenarios, the plain reference "
                      "recursion and pin.rnea against the fast path, and the stability_monitor node over "
                      "localhost DDS (max rate without drops, latency, memory); print a table, --json FILE.")
def run(args: argparse.Namespace) -> int:
    from rover_stability.tools.bench import BenchError, BenchOptions, table
    from rover_stability.tools.bench import run as run_bench

    opts = BenchOptions(short=args.short, json=args.json, params_file=args.params_file,
                        domain_id=args.domain_id, node=not args.no_node, evaluate=not args.no_evaluate,
                        fleet=args.fleet)
    try:
        results = run_bench(opts, log=lambda m: print(m, flush=True))
    except BenchError as exc:
        print(f"rover-stability bench: {exc}", file=sys.stderr)
        return 1
    print(table(results))
    if args.json is not None:
        print(f"wrote {args.json}")
    return 0
