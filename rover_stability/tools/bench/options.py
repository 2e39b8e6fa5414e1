"""What a benchmark run is asked for (:class:`BenchOptions`) and how it fails (:class:`BenchError`)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional


class BenchError(RuntimeError):
    """The benchmark cannot run (node did not start, inputs not matched, results disagree)."""


@dataclass
class BenchOptions:
    """short: the CI smoke run (every figure produced in ~15-20 s; figures only indicative: see
    the package docstring for what it cuts); json: output file; params_file: node params (None:
    the default config/stability_monitor.yaml); domain_id: None = ROS_DOMAIN_ID if set (not 0),
    else one derived from the process id; node: False skips the node figures (NaN); evaluate:
    False skips the offline-evaluation figures (NaN); fleet: True adds the fleet scaling."""

    short: bool = False
    json: Optional[Path] = None
    params_file: Optional[Path] = None
    domain_id: Optional[int] = None
    node: bool = True
    evaluate: bool = True
    fleet: bool = False
