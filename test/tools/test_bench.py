"""``rover-stability bench --short --json F`` as a process: the JSON has every figure as a finite
number and the machine facts. No timing assertion (timings belong to the benchmark, not to CI)."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO_ROOT

#: The figures the benchmark promises (README "Benchmarks").
REQUIRED = (
    "step_us_p50", "step_us_p99", "batch_samples_per_s",
    "node_max_rate_hz", "node_latency_ms_p50", "node_latency_ms_p99", "node_rss_mb", "node_rss_growth_mb",
    "reference_us_per_sample", "fastpath_us_per_sample", "reference_over_fastpath",
    "pinocchio_rnea_us", "fastpath_over_pinocchio",
    "step_numpy_us_p50", "step_numpy_over_step", "batch_one_thread_samples_per_s", "batch_numpy_samples_per_s",
    "batch_over_numpy", "reference_over_step",
    "evaluate_cycles_per_s", "evaluate_no_bag_cycles_per_s", "evaluate_cycle_by_cycle_cycles_per_s",
    "evaluate_decode_cycles_per_s", "evaluate_no_bag_over_cycle_by_cycle", "evaluate_no_bag_time_over_decode",
    "rover_hour_100hz_s", "rover_hour_500hz_s",
)
MACHINE = ("cpu_model", "cores", "python", "numpy", "blas_env", "model_backend")


@pytest.mark.slow
def test_bench_short_writes_complete_json(tmp_path: Path, ros_env: dict[str, str]) -> None:
    out = tmp_path / "bench.json"
    result = subprocess.run([sys.executable, "-m", "rover_stability.cli.main", "bench", "--short", "--json", str(out)],
                            env=ros_env, cwd=REPO_ROOT, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, f"bench exited {result.returncode}\n{result.stdout}\n{result.stderr}"
    data = json.loads(out.read_text())
    missing = [k for k in REQUIRED if k not in data]
    assert not missing, f"missing keys {missing}"
    numbers = {k: v for k, v in data.items() if k not in ("machine", "short")}
    bad = {k: v for k, v in numbers.items()
           if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)}
    assert not bad, f"not finite numbers: {bad}"
    assert data["short"] is True
    assert all(k in data["machine"] for k in MACHINE), data["machine"]
    assert "OPENBLAS_CORETYPE" in data["machine"]["blas_env"]
    assert data["machine"]["model_backend"] == "numba"
    # the table went to stdout
    assert "RoverModel.step p50" in result.stdout
