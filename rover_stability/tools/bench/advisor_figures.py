"""The configuration advisor's figures (issue 21): one ``~/advise_configuration`` call's compute
as the node does it (ConfigurationAdvisor with the node's time budget, the cycle's own output
reused) and the margin sensitivity's cost per cycle, on Example 1 (case04_test3, the rover
tipping backwards over a rising slope), with the IMU attitude (the node's default). ROS-free.

Keys (:data:`ADVISOR_KEYS`): ``advise_ms_p50``, ``advise_ms_p99`` (one advice, all eight joints
free, the default 0.2 rad step, sensitivity computed in the call; wall time), ``advise_cpu_ms_p50``
(the same calls' process CPU time: on a shared VM the wall time also holds the other load's
share), ``advise_calls``;
``sensitivity_ms_per_cycle`` (margin_sensitivity of one cycle: the node's
/stability/margin_sensitivity timer), ``sensitivity_batch_us_per_cycle`` (margin_sensitivities
over the whole run at once: evaluate --sensitivity's cost per cycle).
"""
from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

ADVISOR_KEYS: tuple[str, ...] = ("advise_ms_p50", "advise_ms_p99", "advise_cpu_ms_p50", "advise_calls",
                                 "sensitivity_ms_per_cycle", "sensitivity_batch_us_per_cycle")


def bench_advisor(params: Any, short: bool, log: Callable[[str], None] = print) -> dict[str, Any]:
    """The ADVISOR_KEYS figures (--short: every 40th cycle of the run, else every 8th)."""
    from rover_stability.advisor.configuration_advisor import NODE_TIME_BUDGET, ConfigurationAdvisor
    from rover_stability.advisor.sensitivity import margin_sensitivities, margin_sensitivity
    from rover_stability.model.rover_model import RoverModel
    from rover_stability.pipeline.config import PipelineConfig
    from rover_stability.pipeline.model_stage import evaluate_with_contact_from_geometry
    from rover_stability.scenarios.thesis_scenarios import generate, get_scenario

    tolerance = PipelineConfig().contact_height_tolerance
    series = generate(get_scenario(4, 3), params, 20.0)
    model = RoverModel(params)
    inp, out, lifted = evaluate_with_contact_from_geometry(model, series.model_input(), tolerance)
    every = 40 if short else 8
    rows = range(0, len(inp), every)
    advisor = ConfigurationAdvisor(model, contact_height_tolerance=tolerance, time_budget=NODE_TIME_BUDGET)
    advisor.advise(inp.sample(0), output=out.sample(0), lifted_wheels=lifted[0])          # scipy's import
    advise, cpu, sens = [], [], []
    for i in rows:
        x, o = inp.sample(i), out.sample(i)
        t, c = time.perf_counter(), time.process_time()
        advisor.advise(x, output=o, lifted_wheels=lifted[i])
        advise.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
        t = time.perf_counter()
        margin_sensitivity(model, x, o)
        sens.append(time.perf_counter() - t)
    t = time.perf_counter()
    margin_sensitivities(model, inp, out)
    batch = (time.perf_counter() - t) / len(inp)
    a = np.array(advise) * 1e3
    res = {"advise_ms_p50": float(np.percentile(a, 50)), "advise_ms_p99": float(np.percentile(a, 99)),
           "advise_cpu_ms_p50": float(np.percentile(cpu, 50) * 1e3),
           "advise_calls": len(a), "sensitivity_ms_per_cycle": float(np.median(sens) * 1e3),
           "sensitivity_batch_us_per_cycle": batch * 1e6}
    log(f"advisor: advise p50 {res['advise_ms_p50']:.1f} ms ({len(a)} calls), sensitivity "
        f"{res['sensitivity_ms_per_cycle']:.2f} ms per cycle, batch {res['sensitivity_batch_us_per_cycle']:.0f} us")
    return res
