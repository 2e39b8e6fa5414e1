"""The node under ``sync_policy: stamp`` against evaluate's arrival order (issue 19 review of the s7
merge): a late IMU sample the stamp guard accepts (logged just after its step's joint state, but
stamped after the last accepted IMU sample) reaches the node while it holds that joint state
(pipeline/stamp_sync.StampSynchronizer waits for an IMU stamped at or after it), so the node's
cycle uses it; evaluate, in arrival order, runs that cycle before the sample arrives. The replay
contract (node == evaluate bit for bit, replay --rate under sync_policy stamp) then fails on such a
bag: a known defect, strict xfail until evaluate and the node agree on it (the lead's decision:
evaluate models the hold, or the contract narrows to bags logged in stamp order)."""
from __future__ import annotations

from typing import Any

import pytest

from rover_stability.bag import bag_io
from rover_stability.bag.thesis_bags import slice_series
from rover_stability.model.rover_parameters import load_params
from rover_stability.pipeline.config import PipelineConfig
from rover_stability.pipeline.payloads import payload_of
from rover_stability.pipeline.stability_pipeline import StabilityPipeline
from rover_stability.pipeline.stamp_sync import StampSynchronizer
from rover_stability.scenarios.thesis_scenarios import generate, get_scenario

#: the step whose IMU sample is logged right after its joint state
LATE_STEP = 10


def _late_imu_messages() -> list[tuple[str, int, Any]]:
    """Example 1 from 108 s, 0.4 s at 50 Hz, in arrival order, step LATE_STEP's IMU sample after
    its joint state (the same stamp: after the previous IMU sample's, so the guard accepts it)."""
    series = slice_series(generate(get_scenario(4, 3), load_params(), 50.0), 108.0, 108.4)
    msgs = [(kind, ns, payload_of(kind, m)) for kind, ns, m in bag_io.scenario_messages(series)]
    joint = [i for i, m in enumerate(msgs) if m[0] == "joint_states"][LATE_STEP]
    imu = [i for i, m in enumerate(msgs) if m[0] == "imu"][LATE_STEP]
    assert imu < joint and msgs[imu][1] == msgs[joint][1]
    arrival = msgs[:imu] + msgs[imu + 1:joint + 1] + [msgs[imu]] + msgs[joint + 1:]
    return arrival


def _node_with_stamp_sync(messages: list[tuple[str, int, Any]]) -> list[Any]:
    """The node's order of work under sync_policy stamp (ros/node.StabilityMonitor._on_message and
    _drain, ROS-free): an IMU or terrain message into the pipeline, a joint state held by the real
    StampSynchronizer (its wall-time timeout never reached: a paced replay's next step arrives
    well within sync_timeout) and run, with its cycle, when released."""
    p = StabilityPipeline(load_params(), PipelineConfig())
    sync = StampSynchronizer(0.1, clock=lambda: 0.0)
    results = []
    for kind, ns, payload in messages:
        if kind == "joint_states":
            sync.hold(ns, payload)
        else:
            getattr(p, f"on_{kind}")(ns, **payload)
        for stamp, held in sync.release(p.latest_stamp, p.required_kinds()):
            p.on_joint_state(stamp, **held)
            results.append(p.cycle(stamp))
    return results


@pytest.mark.xfail(strict=True, reason="sync_policy stamp sees a late accepted IMU sample evaluate's "
                                       "arrival order does not (review of the s7 merge)")
def test_the_node_under_stamp_sync_equals_evaluate_on_a_late_accepted_imu_sample() -> None:
    messages = _late_imu_messages()
    evaluate = StabilityPipeline(load_params(), PipelineConfig()).run_messages(messages)
    node = _node_with_stamp_sync(messages)
    assert [r.stamp_ns for r in node] == [r.stamp_ns for r in evaluate]
    assert [r.reason for r in node] == [r.reason for r in evaluate]
    assert sum(r.output is not None for r in evaluate) == len(evaluate) - 1     # the first estimates
    assert [None if r.output is None else float(r.output.margin_min[0]) for r in node] == \
        [None if r.output is None else float(r.output.margin_min[0]) for r in evaluate]


def test_the_stand_in_equals_evaluate_on_the_bag_in_stamp_order() -> None:
    """The test's stand-in for the node is faithful: on the same messages in stamp order (nothing
    late) it gives evaluate's cycles."""
    series = slice_series(generate(get_scenario(4, 3), load_params(), 50.0), 108.0, 108.4)
    messages = [(kind, ns, payload_of(kind, m)) for kind, ns, m in bag_io.scenario_messages(series)]
    evaluate = StabilityPipeline(load_params(), PipelineConfig()).run_messages(messages)
    node = _node_with_stamp_sync(messages)
    assert [r.reason for r in node] == [r.reason for r in evaluate]
    assert [None if r.output is None else float(r.output.margin_min[0]) for r in node] == \
        [None if r.output is None else float(r.output.margin_min[0]) for r in evaluate]
