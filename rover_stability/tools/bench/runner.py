"""The benchmark run: every figure in one process (:func:`run`: model, offline evaluation,
optionally the fleet, then the node), the table on stdout (:func:`table`, with the targets) and
the JSON (``--json FILE``; NaN as null). The figures are defined in the package docstring
(:mod:`rover_stability.tools.bench`)."""
from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rover_stability.tools.bench.advisor_figures import ADVISOR_KEYS
from rover_stability.tools.bench.engine_figures import ENGINE_KEYS
from rover_stability.tools.bench.evaluate_figures import EVALUATE_KEYS
from rover_stability.tools.bench.machine import machine_facts
from rover_stability.tools.bench.model_figures import MODEL_KEYS
from rover_stability.tools.bench.node_figures import NODE_KEYS
from rover_stability.tools.bench.options import BenchOptions

#: Targets on the project's 2-core machine (key: (comparison, value)).
TARGETS: dict[str, tuple[str, float]] = {
    "step_us_p50": ("<=", 75.0), "step_us_p99": ("<=", 400.0), "batch_samples_per_s": (">=", 300000.0),
    "node_max_rate_hz": (">=", 1000.0), "node_latency_ms_p99": ("<=", 1.0), "node_rss_mb": ("<=", 200.0),
    "node_rss_growth_mb": ("<=", 5.0), "node_uss_mb": ("<=", 120.0), "node_cpu_ms_per_cycle": ("<=", 0.5),
    "engine_cycle_us_p50": ("<=", 100.0), "envelope_cost_ratio": ("<=", 0.2),
    "evaluate_no_bag_over_cycle_by_cycle": (">=", 10.0), "evaluate_over_cycle_by_cycle": (">=", 10.0),
    "evaluate_no_bag_time_over_decode": ("<=", 2.0), "advise_ms_p50": ("<=", 20.0),
}
#: Keys every result has (numbers; `machine` is a dict of facts, `short` the mode).
NUMERIC_KEYS: tuple[str, ...] = (MODEL_KEYS + ENGINE_KEYS + NODE_KEYS + ("elapsed_s",) + EVALUATE_KEYS
                                  + ADVISOR_KEYS)


_ROWS: list[tuple[str, str, str]] = [
    ("step_us_p50", "RoverModel.step p50", "us"),
    ("step_us_p99", "RoverModel.step p99", "us"),
    ("step_kinematic_us_p50", "step, kinematic attitude, p50", "us"),
    ("batch_samples_per_s", "RoverModel.evaluate (all scenarios, 100 Hz)", "samples/s"),
    ("step_numpy_us_p50", "numpy path: step p50", "us"),
    ("step_numpy_over_step", "numpy path step / step (p50)", "x"),
    ("batch_one_thread_samples_per_s", "evaluate, numba on one thread", "samples/s"),
    ("batch_numpy_samples_per_s", "numpy path: evaluate", "samples/s"),
    ("batch_over_numpy", "evaluate / numpy path evaluate", "x"),
    ("reference_over_step", "reference recursion / whole step (p50)", "x"),
    ("reference_us_per_sample", "reference recursion (Python loop) per sample", "us"),
    ("fastpath_us_per_sample", "fast path recursion, one sample", "us"),
    ("fastpath_batch_us_per_sample", "fast path recursion, batched, per sample", "us"),
    ("reference_over_fastpath", "reference / fast path (one sample)", "x"),
    ("reference_over_fastpath_batch", "reference / fast path (batched)", "x"),
    ("pinocchio_rnea_us", "pin.rnea (compiled floor)", "us"),
    ("fastpath_over_pinocchio", "fast path (one sample) / pin.rnea", "x"),
    ("engine_cycle_us_p50", "engine: one cycle, envelope on, p50", "us"),
    ("engine_cycle_kinematic_us_p50", "engine: kinematic attitude, envelope on, p50", "us"),
    ("engine_cycle_no_envelope_us_p50", "engine: one cycle, envelope off, p50", "us"),
    ("envelope_cost_ratio", "envelope cost / rest of the cycle", "x"),
    ("evaluate_decode_cycles_per_s", "evaluate: decode the inputs alone (case04_test3)", "cycles/s"),
    ("evaluate_rosbags_decode_cycles_per_s", "evaluate: decode with rosbags (reference)", "cycles/s"),
    ("evaluate_no_bag_cycles_per_s", "evaluate --no-bag, batch, end to end", "cycles/s"),
    ("evaluate_cycles_per_s", "evaluate, batch, with the outputs bag", "cycles/s"),
    ("evaluate_cycle_by_cycle_cycles_per_s", "evaluate: per-cycle pipeline (today's path)", "cycles/s"),
    ("evaluate_no_bag_over_cycle_by_cycle", "evaluate --no-bag / per-cycle", "x"),
    ("evaluate_over_cycle_by_cycle", "evaluate (with bag) / per-cycle", "x"),
    ("evaluate_no_bag_time_over_decode", "evaluate --no-bag time / decode time", "x"),
    ("evaluate_no_bag_one_thread_cycles_per_s", "evaluate --no-bag, one core", "cycles/s"),
    ("rover_hour_100hz_s", "one rover-hour at 100 Hz, one core", "s"),
    ("rover_hour_500hz_s", "one rover-hour at 500 Hz, one core", "s"),
    ("fleet_jobs1_s", "fleet: 30 bags --no-bag, --jobs 1", "s"),
    ("fleet_jobs2_speedup", "fleet: --jobs 2 speedup", "x"),
    ("fleet_cluster2_speedup", "fleet: 2-worker Dask cluster speedup", "x"),
    ("advise_ms_p50", "advise_configuration compute p50 (Example 1)", "ms"),
    ("advise_ms_p99", "advise_configuration compute p99", "ms"),
    ("advise_cpu_ms_p50", "advise_configuration CPU time p50", "ms"),
    ("sensitivity_ms_per_cycle", "margin sensitivity, one cycle", "ms"),
    ("sensitivity_batch_us_per_cycle", "margin sensitivity, batched, per cycle", "us"),
    ("node_max_rate_hz", "node max rate, zero drops", "Hz"),
    ("node_latency_at_max_rate_ms_p50", "node latency at max rate p50", "ms"),
    ("node_latency_ms_p50", "node latency at 500 Hz p50", "ms"),
    ("node_latency_ms_p99", "node latency at 500 Hz p99", "ms"),
    ("node_compute_ms_mean", "node compute per cycle (diagnostics) mean", "ms"),
    ("node_cpu_ms_per_cycle", "node CPU time per cycle at max rate", "ms"),
    ("node_dropped_at_500hz", "node cycles dropped at 500 Hz", ""),
    ("node_rss_mb", "node VmRSS after the 500 Hz run", "MB"),
    ("node_pss_mb", "node PSS (smaps_rollup) after the 500 Hz run", "MB"),
    ("node_uss_mb", "node USS (private) after the 500 Hz run", "MB"),
    ("node_rss_growth_mb", "node VmRSS growth over the run", "MB"),
]


def table(results: dict[str, Any]) -> str:
    """The figures with their targets as a text table."""
    lines = [f"{'figure':50s} {'value':>12s} {'unit':10s} target"]
    for key, label, unit in _ROWS:
        v = results.get(key, math.nan)
        target = ""
        if key in TARGETS:
            op, goal = TARGETS[key]
            ok = (v <= goal) if op == "<=" else (v >= goal)
            target = f"{op} {goal:g}  {'met' if ok else 'MISSED'}"
        lines.append(f"{label:50s} {v:12.4g} {unit:10s} {target}")
    m = results.get("machine", {})
    lines.append(
        f"machine: {m.get('cpu_model')}, {m.get('cores')} cores, Python {m.get('python')}, "
        f"numpy {m.get('numpy')}, load {m.get('loadavg_start')}"
    )
    return "\n".join(lines)


def run(opts: BenchOptions, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Every figure; writes opts.json if set. Raises BenchError.

    --short also starts the node before the model figures, so that it loads (a few seconds:
    numba, rclpy, the kernels) while they run; the full run starts it when its figures begin."""
    from rover_stability.model.rover_parameters import load_params
    from rover_stability.ros import dds_environment
    from rover_stability.tools.bench import engine_figures, model_figures, node_figures

    t_start = time.monotonic()
    dds_environment.apply(domain=node_figures.choose_domain(opts.domain_id))
    results: dict[str, Any] = {"short": opts.short, "machine": machine_facts()}
    params = load_params()
    params_file = node_figures.params_file_or_default(opts.params_file)
    early_node = node_figures.start_node(params_file) if opts.short and opts.node else None
    try:
        model = model_figures.bench_model(params, model_figures.SHORT if opts.short else model_figures.FULL, log)
        results["machine"]["model_backend"] = model.pop("model_backend")
        results.update(model)
        results.update(engine_figures.bench_engine(
            params, engine_figures.SHORT if opts.short else engine_figures.FULL, log))
        from rover_stability.tools.bench.advisor_figures import bench_advisor

        results.update(bench_advisor(params, opts.short, log))
        if opts.evaluate:
            from rover_stability.tools.bench import evaluate_figures

            results.update(evaluate_figures.bench_evaluate_short(log) if opts.short
                           else evaluate_figures.bench_evaluate(log))
        else:
            results.update({k: math.nan for k in EVALUATE_KEYS})
        if opts.fleet:
            from rover_stability.tools.bench.evaluate_figures import bench_fleet

            results.update(bench_fleet(log))
        if opts.node:
            node, early_node = early_node, None  # bench_node owns it now
            results.update(node_figures.bench_node(
                params_file, params, node_figures.SHORT if opts.short else node_figures.FULL, log, node=node))
        else:
            results.update({k: math.nan for k in NODE_KEYS})
    finally:
        if early_node is not None:
            early_node.close()
    results["machine"]["loadavg_end"] = list(os.getloadavg())
    results["elapsed_s"] = time.monotonic() - t_start
    if opts.json is not None:
        Path(opts.json).write_text(json.dumps(_json_safe(results), indent=2, sort_keys=True, allow_nan=False) + "\n")
    return results


def _json_safe(x: Any) -> Any:
    """NaN/inf -> None (strict JSON), recursively."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
