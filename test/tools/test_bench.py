"""``rover-stability bench --short --json F`` as a process: the JSON has every figure docs/benchmarks.md
lists as a finite number, the machine facts, and the table went to stdout. No timing assertion
(timings belong to the benchmark, not to CI). And the benchmark's parts keep rclpy in the node
figures."""
from __future__ import annotations

import ast
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO_ROOT

import rover_stability.tools.bench as bench_package

MACHINE = ("cpu_model", "cores", "python", "numpy", "blas_env", "model_backend")
#: Top-level names of the ROS Python packages (as in test/test_architecture.py).
ROS_PACKAGES = ("rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs",
                "diagnostic_msgs", "std_srvs", "visualization_msgs", "lifecycle_msgs", "rover_stability_msgs")


def readme_keys() -> tuple[list[str], list[str]]:
    """The JSON keys docs/benchmarks.md lists between its bench-keys markers: (every run's,
    --fleet's)."""
    text = (REPO_ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    block = text.split("<!-- bench-keys -->", 1)[1].split("<!-- /bench-keys -->", 1)[0]
    every, fleet = [], []
    for line in block.splitlines():
        keys = [k for k in re.findall(r"`([a-z0-9_]+)`", line) if k not in ("short", "machine")]
        (fleet if "--fleet" in line else every).extend(keys)
    return every, fleet


def test_readme_lists_the_keys() -> None:
    every, fleet = readme_keys()
    assert len(every) > 50 and len(fleet) == 7, (every, fleet)
    assert len(set(every + fleet)) == len(every + fleet), "a key listed twice"


@pytest.mark.slow
def test_bench_short_writes_complete_json(tmp_path: Path, ros_env: dict[str, str]) -> None:
    out = tmp_path / "bench.json"
    # -P: the installed package (its compiled-kernel cache), not the source tree in the cwd
    result = subprocess.run([sys.executable, "-P", "-m", "rover_stability.cli.main", "bench", "--short",
                             "--json", str(out)],
                            env=ros_env, cwd=REPO_ROOT, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, f"bench exited {result.returncode}\n{result.stdout}\n{result.stderr}"
    data = json.loads(out.read_text())
    every, _ = readme_keys()
    missing = [k for k in every if k not in data]
    assert not missing, f"missing keys {missing}"
    numbers = {k: v for k, v in data.items() if k not in ("machine", "short")}
    unlisted = sorted(set(numbers) - set(every))
    assert not unlisted, f"keys docs/benchmarks.md does not list: {unlisted}"
    bad = {k: v for k, v in numbers.items()
           if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)}
    assert not bad, f"not finite numbers: {bad}"
    assert data["short"] is True
    assert all(k in data["machine"] for k in MACHINE), data["machine"]
    assert "OPENBLAS_CORETYPE" in data["machine"]["blas_env"]
    assert data["machine"]["model_backend"] == "numba"
    # the table went to stdout, one row per figure it shows
    assert "RoverModel.step p50" in result.stdout
    assert "node max rate, zero drops" in result.stdout
    assert "evaluate --no-bag, batch, end to end" in result.stdout


def _ros_imports(path: Path) -> tuple[list[str], list[str]]:
    """ROS package imports of a module: (at module level, inside functions or classes)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    top_level = {id(node) for node in tree.body}
    top, nested = [], []
    for node in ast.walk(tree):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                 else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
        ros = [n for n in names if n.split(".")[0] in ROS_PACKAGES]
        (top if id(node) in top_level else nested).extend(ros)
    return top, nested


def test_only_the_node_figures_import_ros() -> None:
    """model, evaluate, machine, options and runner import no ROS package (so `bench --no-node`
    and the offline figures run without DDS); node_figures only inside its functions."""
    folder = Path(bench_package.__file__).parent
    modules = sorted(folder.glob("*.py"))
    assert {p.stem for p in modules} >= {"model_figures", "evaluate_figures", "node_figures", "machine", "runner"}
    for path in modules:
        top, nested = _ros_imports(path)
        assert not top, f"{path.name} imports {top} at module level"
        if path.stem == "node_figures":
            assert "rclpy" in nested
        else:
            assert not nested, f"{path.name} imports {nested}"


class _NodeOfCapacity:
    """Stands in for the node bench in the rate search: a run is clean up to capacity_hz."""

    def __init__(self, capacity_hz: float) -> None:
        self.capacity_hz = capacity_hz
        self.rates: list[float] = []

    def run(self, rate_hz: float, seconds: float, *, warmup_s: float, drain_s: float) -> object:
        import numpy as np

        from rover_stability.tools.bench.node_figures import _RunResult

        self.rates.append(rate_hz)
        sent = max(1, int(rate_hz * seconds))
        answered = sent if rate_hz <= self.capacity_hz else sent - 1
        return _RunResult(rate_hz, sent, answered, 0, np.ones(answered), rate_hz)


@pytest.mark.parametrize(("mode", "capacity_hz", "rates", "best"), [
    # the full run: double from 125 Hz until a drop, then three bisections
    ("full", 750.0, [125.0, 250.0, 500.0, 1000.0, 750.0, 875.0, 812.5], 750.0),
    ("full", 5000.0, [125.0, 250.0, 500.0, 1000.0, 2000.0, 4000.0], 4000.0),
    ("full", 100.0, [125.0, 62.5, 93.8, 109.4], 93.8),
    # --short: upward from 250 Hz until a drop or 4 kHz, no bisection; a failing first probe
    # halved up to three times
    ("short", 750.0, [250.0, 500.0, 1000.0], 500.0),
    ("short", 300.0, [250.0, 500.0], 250.0),
    ("short", 1500.0, [250.0, 500.0, 1000.0, 2000.0], 1000.0),
    ("short", 5000.0, [250.0, 500.0, 1000.0, 2000.0, 4000.0], 4000.0),
    ("short", 100.0, [250.0, 125.0, 62.5], 62.5),
    ("short", 40.0, [250.0, 125.0, 62.5, 31.25], 31.25),
    ("short", 10.0, [250.0, 125.0, 62.5, 31.25], 0.0),
])
def test_rate_search(mode: str, capacity_hz: float, rates: list[float], best: float) -> None:
    from dataclasses import replace

    from rover_stability.tools.bench import node_figures

    sampling = replace(node_figures.FULL if mode == "full" else node_figures.SHORT, settle_s=0.0)
    node = _NodeOfCapacity(capacity_hz)
    found, run = node_figures.find_max_rate(node, sampling, lambda line: None)  # type: ignore[arg-type]
    assert node.rates == rates
    assert found == best
    assert (run is None) == (best == 0.0)
    if run is not None:
        assert run.rate_hz == best and run.clean
