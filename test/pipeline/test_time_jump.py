"""Jumps back in time (issue 20 item 1, pipeline/time_jump.py): a stamp more than
time_jump_tolerance behind the newest one clears every buffer and estimator state, is counted,
and the pipeline resumes on the new timeline; a smaller step back stays refused. evaluate of a
bag that loops gives the loop's cycles again, exactly as a fresh pipeline gives them, and as
the pipeline fed in recording order (the node's order) gives them."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_batch_evaluate import assert_same_evaluation

from rover_stability.bag import bag_io
from rover_stability.model.margins import OK, UNKNOWN
from rover_stability.model.rover_parameters import load_params
from rover_stability.pipeline.config import PipelineConfig
from rover_stability.pipeline.stability_pipeline import StabilityPipeline
from rover_stability.pipeline.time_jump import TimeJumpDetector, timelines

S = 1_000_000_000
T0 = 1000 * S
DT = 20_000_000                                              # 50 Hz
Q0 = np.zeros(12)
Q0[4:8] = [math.pi / 4, -math.pi / 4, -math.pi / 4, math.pi / 4]
FLAT = {"ground_height": np.zeros(4), "slope_longitudinal": np.zeros(4), "slope_lateral": np.zeros(4),
        "contact_hint": np.zeros(4, dtype=np.uint8)}
IMU = {"orientation_xyzw": [0.0, 0.0, 0.0, 1.0], "orientation_covariance0": 0.0,
       "angular_velocity_body": [0.0, 0.0, 0.0], "linear_acceleration_body": [0.0, 0.0, 3.63]}
JOINT = {"names": ["differential_r", "differential_l", "conjunctional_r", "conjunctional_l", "shoulder_rf",
                   "shoulder_rr", "shoulder_lf", "shoulder_lr", "wheel_rf", "wheel_rr", "wheel_lf", "wheel_lr"],
         "position": Q0, "velocity": np.zeros(12)}


def step(p: StabilityPipeline, ns: int, *, imu: bool = True, terrain: bool = True):
    if imu:
        p.on_imu(ns, **IMU)
    if terrain:
        p.on_terrain(ns, **FLAT)
    p.on_joint_state(ns, **JOINT)
    return p.cycle(ns)


def test_detector_rule() -> None:
    d = TimeJumpDetector(1.0)
    assert d.check("imu", 10 * S) is None and d.check("joint_states", 9 * S) is None     # 1 s back: no jump
    jump = d.check("terrain", 9 * S - 1)                                                 # just over 1 s
    assert jump is not None and (jump.kind, jump.stamp_ns, jump.newest_ns, d.count) == ("terrain", 9 * S - 1, 10 * S, 1)
    assert "behind the newest input stamp 10.000000000 s" in jump.describe()
    assert d.check("imu", 9 * S) is None and d.newest_ns == 9 * S                        # the new timeline
    line = timelines(["imu", "imu", "joint_states", "imu", "imu"],
                     np.array([5, 6, 6, 1, 2], dtype=np.int64) * S, 1.0)
    assert line.tolist() == [0, 0, 0, 1, 1]


def test_a_jump_back_clears_the_state_and_resumes_on_the_new_timeline() -> None:
    p = StabilityPipeline(load_params(), PipelineConfig())
    results = [step(p, T0 + k * DT) for k in range(50)]
    assert results[0].level == UNKNOWN and all(r.level == OK for r in results[1:]), results[1].reason
    # a step back under the tolerance (0.5 s) is refused as before, and is no jump
    r = step(p, T0 + 49 * DT - S // 2)
    assert r.level == UNKNOWN and r.reason.startswith("joint_states stamp went backwards") and p.time_jumps.count == 0
    assert step(p, T0 + 50 * DT).level == OK                                   # the old timeline goes on
    # 10 s back: a jump; the old IMU samples are gone with the buffers (terrain_source auto: the
    # support plane would stand in for the terrain, were there an IMU attitude)
    back = T0 - 10 * S
    r = step(p, back, imu=False, terrain=False)
    assert p.time_jumps.count == 1 and p.time_jumps.last is not None and p.time_jumps.last.kind == "joint_states"
    assert r.level == UNKNOWN and r.reason == "estimating joint accelerations (first joint state); no imu received"
    # the new timeline's inputs: known from the next cycle on (the first after the jump only
    # lacks the joint acceleration, as any first joint state)
    assert step(p, back + DT).level == OK
    assert all(step(p, back + k * DT).level == OK for k in range(2, 10)) and p.time_jumps.count == 1


def test_an_imu_jump_clears_the_joint_estimator_too() -> None:
    p = StabilityPipeline(load_params(), PipelineConfig(time_jump_tolerance=2.0))
    for k in range(10):
        step(p, T0 + k * DT)
    p.on_imu(T0 - 3 * S, **IMU)                                # 3 s back > 2 s: a jump
    assert p.time_jumps.count == 1
    r = step(p, T0 - 3 * S + DT)
    assert r.level == UNKNOWN and r.reason.startswith("estimating joint accelerations (first joint state)")


def _loop_bag(path: Path, loops: int) -> int:
    """Example 1 from 108 s, 2 s, recorded `loops` times with the same header stamps (a bag
    that loops: log times go on, stamps restart). Returns the joint states per loop."""
    from rover_stability.bag.thesis_bags import slice_series
    from rover_stability.scenarios.thesis_scenarios import generate, get_scenario

    series = slice_series(generate(get_scenario(4, 3), load_params(), 50.0), 108.0, 110.0)
    msgs = list(bag_io.scenario_messages(series))
    span = msgs[-1][1] - msgs[0][1] + DT
    qos = [bag_io.input_qos()]
    topics = [(kind, *bag_io.INPUT_TOPICS[kind], qos) for kind in bag_io.STEP_ORDER]
    bag_io.write_bag(path, topics, [(kind, ns + k * span, msg) for k in range(loops) for kind, ns, msg in msgs])
    return sum(kind == "joint_states" for kind, _, _ in msgs)


@pytest.mark.parametrize("overrides", [{}, pytest.param({"criterion": "dynamic_margin", "time_to_tip_warn": 3.0},
                                                          marks=pytest.mark.exhaustive)],
                         ids=["default", "dynamic-warn-early"])
def test_evaluate_of_a_looping_bag(tmp_path: Path, overrides: dict) -> None:
    from rover_stability.tools.evaluate import run_bag

    n = _loop_bag(tmp_path / "loop", 2)
    _loop_bag(tmp_path / "once", 1)
    looped = run_bag(tmp_path / "loop", overrides=overrides)
    once = run_bag(tmp_path / "once", overrides=overrides)
    assert len(looped.cycles) == 2 * n and len(once.cycles) == n and once.method == looped.method == "batch"
    assert looped.stamps_ns == once.stamps_ns * 2
    # the second loop starts afresh: its cycles are the first loop's, field for field
    for a, b, c in zip(looped.cycles[:n], looped.cycles[n:], once.cycles):
        assert (a.stamp_ns, a.level, a.reason) == (b.stamp_ns, b.level, b.reason) == (c.stamp_ns, c.level, c.reason)
        if c.output is not None:
            for x in (a, b):
                np.testing.assert_allclose(x.output.margin_min, c.output.margin_min, rtol=1e-9, atol=1e-12)
    assert sum(c.level != UNKNOWN for c in looped.cycles[n:]) == n - 1
    # the batch (timeline by timeline) equals the per-cycle pipeline on every column and field
    assert_same_evaluation(looped, run_bag(tmp_path / "loop", overrides=overrides, method="cycle"))
    # the node's order: every message as recorded (log time), one pipeline, one jump
    settings = looped.settings
    p = StabilityPipeline(settings.rover, settings.pipeline)
    arrays = bag_io.read_input_arrays(tmp_path / "loop")
    node = p.run_messages(_log_order(arrays))
    assert p.time_jumps.count == 1
    assert [(r.stamp_ns, r.level, r.reason) for r in node] == [(c.stamp_ns, c.level, c.reason) for c in looped.cycles]


def _log_order(arrays: bag_io.InputArrays) -> list:
    """The bag's messages in recording order, log time (what a node subscribed to it receives)."""
    rows = [(int(t), bag_io.KIND_ORDER[kind], kind, int(ns), payload)
            for kind in bag_io.STEP_ORDER
            for t, ns, payload in zip(arrays.arrays[kind].log_time_ns.tolist(), arrays.stamp_ns[kind].tolist(),
                                      arrays.payloads(kind))]
    rows.sort(key=lambda r: (r[0], r[1]))
    return [(kind, ns, payload) for _t, _r, kind, ns, payload in rows]
