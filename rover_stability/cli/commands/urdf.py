"""``rover-stability urdf [--rover-config YAML] [--out FILE]``: the rover as a URDF."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rover_stability.cli.main import register

DESCRIPTION = (
    "Write the rover as a URDF generated from the rover parameters the model runs on "
    "(config/rover.yaml, or --rover-config): base_link at the platform centre (REP 103), the 12 "
    "joints with the /joint_states names (wheels continuous), joint limits, masses, centres of "
    "mass, inertias, simple visuals and collision shapes. For robot_state_publisher, RViz2 and "
    "Foxglove (docs/guide/monitor.md)."
)


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rover-config", type=Path, default=None, metavar="YAML",
                        help="rover parameter file (default: the installed config/rover.yaml)")
    parser.add_argument("--out", type=Path, default=None, metavar="FILE",
                        help="write the URDF here (default: standard output)")


@register("urdf", help="write the rover as a URDF (robot_state_publisher, RViz2, Foxglove)",
          arguments=_arguments, description=DESCRIPTION)
def run(args: argparse.Namespace) -> int:
    from rover_stability.model.rover_parameters import ParameterError, load_params
    from rover_stability.tools.urdf import rover_urdf

    prog = "rover-stability urdf"
    try:
        text = rover_urdf(load_params(args.rover_config))
    except (ParameterError, ValueError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        tmp = args.out.with_name(args.out.name + ".tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(args.out)
    except OSError as exc:
        print(f"{prog}: error: cannot write {args.out}: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {args.out}", file=sys.stderr)
    return 0
