"""The engine's own cost per cycle: the node's one computation between decode and encode
(:meth:`rover_stability.ros.pipeline_engine.PipelineEngine.run`: one time step's decoded imu,
terrain and joint state in, the cycle's output columns out), timed call by call in this process
without DDS, decode or encode. Keys: :data:`ENGINE_KEYS` (defined in the package docstring);
samples: :data:`FULL` / :data:`SHORT`. No ROS import (the decoder and the engine are ROS-free)."""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

ENGINE_KEYS: tuple[str, ...] = (
    "engine_cycle_us_p50",
    "engine_cycle_kinematic_us_p50",
    "engine_cycle_no_envelope_us_p50",
    "envelope_cost_ratio",
    "engine_cycles",
)
#: The time steps fed: the node figures' scenario (sinusoidal surface, four wheels) at this rate.
ENGINE_SCENARIO = (9, 1)
ENGINE_RATE_HZ = 500.0


@dataclass(frozen=True)
class EngineSampling:
    """cycles: timed cycles per configuration (after `warmup` untimed ones: the estimators
    settle, the kernels are loaded)."""

    cycles: int
    warmup: int


#: The full run: 1 000 cycles per configuration; --short: 60 (the envelope costs ms per cycle).
FULL = EngineSampling(cycles=1000, warmup=50)
SHORT = EngineSampling(cycles=60, warmup=10)


def input_steps(n: int, params: Any) -> list[list[tuple[str, Any]]]:
    """n time steps of the scenario, each [(kind, decoded one-row columns)] in the order imu,
    terrain, joint_states: the scenario's messages serialized by rosbags and decoded as the node
    decodes them (ros/conversions.InputDecoder)."""
    from rover_stability.bag import bag_io as bagio
    from rover_stability.bag.typestore import typestore
    from rover_stability.ros.conversions import InputDecoder
    from rover_stability.scenarios.thesis_scenarios import generate, get_scenario

    store = typestore()
    scenario = get_scenario(*ENGINE_SCENARIO)
    series = generate(replace(scenario, duration=min(scenario.duration, n / ENGINE_RATE_HZ + 0.01)), params,
                      ENGINE_RATE_HZ)
    decoder = InputDecoder(store)
    steps: list[list[tuple[str, Any]]] = []
    current: list[tuple[str, Any]] = []
    for kind, _ns, msg in bagio.scenario_messages(series, store):
        data = bytes(store.serialize_cdr(msg, bagio.INPUT_TOPICS[kind][1]))
        current.append((kind, decoder.decode(kind, data)))
        if kind == "joint_states":
            steps.append(current)
            current = []
    return steps[:n]


def time_cycles(overrides: Mapping[str, Any], steps: list[list[tuple[str, Any]]], warmup: int) -> np.ndarray:
    """(cycles,) wall time (us) of PipelineEngine.run per time step after `warmup` steps, the
    engine configured as the node with the default params file and `overrides`."""
    from rover_stability.model.kernel_cache import warm_step
    from rover_stability.pipeline.monitor_settings import node_settings
    from rover_stability.ros.pipeline_engine import PipelineEngine

    engine = PipelineEngine(node_settings(None, dict(overrides)))
    try:
        warm_step(engine.pipeline.model)
    except ValueError:
        pass
    clock = time.perf_counter_ns
    out = np.empty(len(steps) - warmup)
    for i, step in enumerate(steps):
        t0 = clock()
        result = engine.run(step)
        dt = clock() - t0
        if i >= warmup:
            out[i - warmup] = dt / 1e3
        if i == warmup and not result.results:
            raise RuntimeError("the engine ran no cycle for a joint state")
    return out


def bench_engine(params: Any, sampling: EngineSampling, log: Callable[[str], None] = print) -> dict[str, float]:
    """The engine figures (:data:`ENGINE_KEYS`)."""
    steps = input_steps(sampling.cycles + sampling.warmup, params)
    cases: dict[str, dict[str, Any]] = {"engine_cycle_us_p50": {"acceleration_envelope": True},
             "engine_cycle_kinematic_us_p50": {"acceleration_envelope": True, "attitude_source": "kinematic"},
             "engine_cycle_no_envelope_us_p50": {"acceleration_envelope": False}}
    out: dict[str, float] = {"engine_cycles": float(len(steps) - sampling.warmup)}
    for key, overrides in cases.items():
        us = time_cycles(overrides, steps, sampling.warmup)
        out[key] = float(np.percentile(us, 50))
        log(f"  engine {overrides}: p50 {out[key]:.1f} us, p99 {np.percentile(us, 99):.1f} us over {us.size} cycles")
    rest = out["engine_cycle_no_envelope_us_p50"]
    out["envelope_cost_ratio"] = (out["engine_cycle_us_p50"] - rest) / rest if rest > 0 else math.nan
    return out
