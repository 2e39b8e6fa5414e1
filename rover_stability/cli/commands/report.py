"""``rover-stability report RESULTS... --out DIR [--labels ...]``: figures and a summary;
``rover-stability report OUTDIR [--out DIR]`` on a fleet OUTDIR (with fleet.csv): the fleet
report (:mod:`rover_stability.tools.fleet_report`; default --out: OUTDIR).

RESULTS: evaluate output directories, results CSV files or MCAP bags (dir or .mcap file) of the
/stability/* topics. Writes the thesis-style figures and DIR/summary.md (see
:mod:`rover_stability.tools.report`) and prints the summary. DIR may exist: only the report's own
files are overwritten.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rover_stability.cli.main import register

DESCRIPTION = (
    "Plot one or more runs like the thesis's chapter 5 (attitude, normal forces, universal vs "
    "critical moments about y and x, the universal moment's parts, margins with the level) and "
    "write DIR/summary.md (first WARN/ALARM, loss-of-contact intervals, minimum margin), which "
    "is also printed. RESULTS: evaluate output dirs, results CSVs or MCAP bags of the "
    "/stability/* topics. DIR may exist: the report overwrites only its own files. A fleet OUTDIR of "
    "`evaluate` (with fleet.csv): the fleet page OUTDIR/report.html (sortable table, worst bags "
    "first, fleet figures inline) and each bag's report in OUTDIR/<bag>/report/."
)


def _arguments(parser: argparse.ArgumentParser) -> None:
    # RESULTS and --out are checked in run(), not by argparse: `rover-stability report` with no
    # arguments must still parse (test_package checks every planned subcommand that way).
    parser.add_argument("results", nargs="*", type=Path, metavar="RESULTS",
                        help="evaluate output DIR, results CSV, or MCAP bag (dir or .mcap); one or more")
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help="report directory (created if needed; required, except for a fleet OUTDIR)")
    parser.add_argument("--labels", nargs="+", metavar="LABEL",
                        help="one legend label per RESULTS (default: their names)")


@register("report", help="write plots and a summary of one or more runs", arguments=_arguments,
          description=DESCRIPTION)
def run(args: argparse.Namespace) -> int:
    from rover_stability.results.table import ResultsError
    from rover_stability.tools.report import make_report

    if not args.results:
        print("rover-stability report: error: give one or more RESULTS and --out DIR "
              "(see rover-stability report --help)", file=sys.stderr)
        return 2
    if args.labels is not None and len(args.labels) != len(args.results):
        print(f"rover-stability report: error: {len(args.labels)} --labels for "
              f"{len(args.results)} results", file=sys.stderr)
        return 2
    if len(args.results) == 1 and (args.results[0] / "fleet.csv").is_file():
        from rover_stability.tools.fleet_report import make_fleet_report

        try:
            fleet = make_fleet_report(args.results[0], args.out)
        except (ResultsError, ValueError, OSError) as exc:
            print(f"rover-stability report: error: {exc}", file=sys.stderr)
            return 1
        print(fleet.to_text(), end="")
        print(f"report written to {fleet.html}")
        return 0
    if args.out is None:
        print("rover-stability report: error: give --out DIR (see rover-stability report --help)", file=sys.stderr)
        return 2
    try:
        summary = make_report(args.results, args.out, args.labels)
    except (ResultsError, ValueError) as exc:
        print(f"rover-stability report: error: {exc}", file=sys.stderr)
        return 1
    print(summary.to_markdown(), end="")
    print(f"report written to {summary.out} (report.html, summary.md and the figures)")
    return 0
