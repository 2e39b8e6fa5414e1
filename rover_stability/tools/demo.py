"""The end-to-end demo (``rover-stability demo``, ``make main``).

Example 1 of the thesis (menu case 4, test 3: conjunctional and shoulder joints closing on
flat ground while the wheels accelerate at 5 m/s^2; the rear wheels lift off near 123 s) goes
through the live node and through the offline evaluation, and both become one report:

1. the input bag ``bags/thesis/case04_test3`` (regenerated into ``OUT/input`` when the clone
   has none);
2. ``replay --with-node --fast``: a ``stability_monitor`` (sync_policy stamp) on localhost DDS,
   its /stability/* outputs recorded into ``OUT/recording``;
3. ``evaluate`` of the same bag into ``OUT/evaluate`` (no DDS; in a child process while the
   replay runs) and the largest difference between the node's outputs and evaluate's (equal
   up to 1e-9 expected, in practice 0);
4. ``report.make_report([OUT/recording, OUT/evaluate], OUT/report)``: figures and summary.md.

OUT (default build/demo) is removed first. DDS stays on localhost
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in ROS_DOMAIN_ID from the environment, else
:data:`DEMO_DOMAIN_ID`.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rover_stability.ros.node_process import module_command, module_env

DEMO_SCENARIO = "case04_test3"
DEFAULT_BAG = Path("bags/thesis") / DEMO_SCENARIO
DEFAULT_OUT = Path("build/demo")
DEMO_DOMAIN_ID = 57
TOLERANCE = 1e-9


@dataclass
class DemoResult:
    """Paths and numbers of a demo run (timings in s)."""

    out: Path
    bag: Path
    recording: Path
    evaluation: Path
    report: Path | None
    max_difference: dict[str, float]
    timings: dict[str, float] = field(default_factory=dict)
    summary: Any = None
    replay_ok: bool = False

    @property
    def ok(self) -> bool:
        return self.replay_ok and all(d <= TOLERANCE for d in self.max_difference.values())


MARKER = ".rover_stability_demo"


def _clear(out: Path) -> None:
    """Remove a previous demo output (only a directory the demo made: it holds MARKER, or is
    empty), then create `out` with the marker."""
    if out.exists():
        if not out.is_dir() or not ((out / MARKER).is_file() or not any(out.iterdir())):
            raise FileExistsError(f"{out}: exists and is not a demo output (no {MARKER}); not removing it")
        shutil.rmtree(out)
    out.mkdir(parents=True)
    (out / MARKER).write_text("written by rover-stability demo; removed by the next demo run\n", encoding="utf-8")


def _input_bag(bag: Path | None, out: Path, log: Callable[[str], None]) -> Path:
    if bag is not None:
        return Path(bag)
    if (DEFAULT_BAG / "metadata.yaml").is_file():
        return DEFAULT_BAG
    from rover_stability.bag.thesis_bags import generate_bags

    log(f"{DEFAULT_BAG} not found: generating {DEMO_SCENARIO} into {out / 'input'}")
    generate_bags(out / "input", names=[DEMO_SCENARIO])
    return out / "input" / DEMO_SCENARIO


def run_demo(out: Path = DEFAULT_OUT, bag: Path | None = None, log: Callable[[str], None] = print) -> DemoResult:
    """Run the demo (see the module docstring)."""
    from rover_stability.bag import compare as bagcompare
    from rover_stability.ros import dds_environment
    from rover_stability.tools.replay import ReplayOptions, replay

    dds_environment.apply(DEMO_DOMAIN_ID)
    out = Path(out)
    _clear(out)
    timings: dict[str, float] = {}
    start = time.perf_counter()
    source = _input_bag(bag, out, log)
    recording, evaluation = out / "recording", out / "evaluate"

    # the offline evaluation runs in a child process meanwhile (no DDS; a second core)
    log(f"== evaluate {source} offline (no DDS, in a child process) into {evaluation}")
    t_eval = time.perf_counter()
    evaluator = subprocess.Popen(
        module_command("rover_stability.cli.main", "evaluate", str(source), "--out", str(evaluation)),
        env=module_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        log(
            f"== replay {source} through a live stability_monitor (--with-node --fast), "
            f"ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}, localhost only"
        )
        t = time.perf_counter()
        rep = replay(source, ReplayOptions(fast=True, with_node=True, record=recording, node_log=out / "node.log"), log)
        timings["replay"] = time.perf_counter() - t
        for line in rep.lines():
            log(f"   {line}")
        text, _ = evaluator.communicate(timeout=3600)
    finally:
        if evaluator.poll() is None:
            evaluator.kill()
            evaluator.wait()
    timings["replay and evaluate"] = time.perf_counter() - t_eval  # in parallel
    for line in text.splitlines():
        log(f"   evaluate: {line}")
    if evaluator.returncode != 0:
        raise RuntimeError(f"evaluate failed (exit {evaluator.returncode})")

    # the topics both hold (the recording also has the node's own: markers, diagnostics)
    from rover_stability.results.messages import OUTPUT_TOPICS

    diff = bagcompare.max_differences(recording, evaluation / "outputs", [t for t, _ in OUTPUT_TOPICS.values()])
    worst = max(diff.values()) if diff else float("nan")
    log(
        f"== live node vs evaluate: largest difference {worst:.3g} over {len(diff)} topics "
        f"({'equal' if worst <= TOLERANCE else 'DIFFERENT'} within {TOLERANCE:g})"
    )

    from rover_stability.tools.report import make_report

    report_dir = out / "report"
    t = time.perf_counter()
    log(f"== report into {report_dir}")
    summary = make_report([recording, evaluation], report_dir, labels=["live node (replay)", "offline evaluate"])
    timings["report"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - start
    return DemoResult(
        out=out,
        bag=source,
        recording=recording,
        evaluation=evaluation,
        report=report_dir,
        max_difference=diff,
        timings=timings,
        summary=summary,
        replay_ok=rep.ok,
    )
