"""evaluate under ``sync_policy: stamp`` is the node's order of work (issue 19 review of the s7
merge): a late IMU sample the stamp guard accepts (logged just after its step's joint state, but
stamped after the last accepted IMU sample) reaches the node while it holds that joint state
(pipeline/stamp_sync.StampSynchronizer waits for an IMU stamped at or after it), so the node's
cycle uses it. evaluate with the node's sync_policy stamp moves each joint state to when that
node runs it (stamp_sync.release_log_times, bag_io.InputArrays.held_by_stamp_sync) and gives the
same cycles; with sync_policy latest (the default) it runs the joint state on arrival, before the
sample, as such a node does."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rover_stability.bag import bag_io
from rover_stability.bag.thesis_bags import slice_series
from rover_stability.model.rover_parameters import load_params
from rover_stability.pipeline.config import PipelineConfig
from rover_stability.pipeline.monitor_settings import node_settings
from rover_stability.pipeline.payloads import payload_of
from rover_stability.pipeline.stability_pipeline import StabilityPipeline
from rover_stability.pipeline.stamp_sync import StampSynchronizer
from rover_stability.scenarios.thesis_scenarios import generate, get_scenario
from rover_stability.tools.evaluate import run_bag

#: the step whose IMU sample is logged right after its joint state
LATE_STEP = 10


def _late_imu_messages(bag: Path | None = None) -> list[tuple[str, int, Any]]:
    """Example 1 from 108 s, 0.4 s at 50 Hz, in arrival order, step LATE_STEP's IMU sample after
    its joint state (the same stamp: after the previous IMU sample's, so the guard accepts it);
    written to `bag` with the arrival order's log times (the stamps, the late sample 1 ns after
    its joint state)."""
    series = slice_series(generate(get_scenario(4, 3), load_params(), 50.0), 108.0, 108.4)
    msgs = list(bag_io.scenario_messages(series))
    joint = [i for i, m in enumerate(msgs) if m[0] == "joint_states"][LATE_STEP]
    imu = [i for i, m in enumerate(msgs) if m[0] == "imu"][LATE_STEP]
    assert imu < joint and msgs[imu][1] == msgs[joint][1]
    arrival = msgs[:imu] + msgs[imu + 1:joint + 1] + [msgs[imu]] + msgs[joint + 1:]
    if bag is not None:
        topics = [(kind, *bag_io.INPUT_TOPICS[kind], [bag_io.input_qos()]) for kind in bag_io.STEP_ORDER]
        late = arrival.index(msgs[imu])
        bag_io.write_bag(bag, topics, [(kind, ns + (i == late), m) for i, (kind, ns, m) in enumerate(arrival)])
    return [(kind, ns, payload_of(kind, m)) for kind, ns, m in arrival]


def _node_with_stamp_sync(messages: list[tuple[str, int, Any]], config: PipelineConfig | None = None) -> list[Any]:
    """The node's order of work under sync_policy stamp (ros/node.StabilityMonitor._on_message and
    _drain, ROS-free): an IMU or terrain message into the pipeline, a joint state held by the real
    StampSynchronizer (its wall-time timeout never reached: a paced replay's next step arrives
    well within sync_timeout) and run, with its cycle, when released."""
    p = StabilityPipeline(load_params(), config if config is not None else PipelineConfig())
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


def _margins(cycles: Any) -> list[Any]:
    return [None if r.output is None else float(r.output.margin_min[0]) for r in cycles]


def test_evaluate_under_stamp_sync_equals_the_node_on_a_late_accepted_imu_sample(tmp_path: Path) -> None:
    bag = tmp_path / "late_imu"
    messages = _late_imu_messages(bag)
    config = node_settings(None, {"sync_policy": "stamp"}).pipeline
    node = _node_with_stamp_sync(messages, config)
    assert sum(r.output is not None for r in node) == len(node) - 1     # the first estimates
    for method in ("batch", "cycle"):
        ev = run_bag(bag, method=method, overrides={"sync_policy": "stamp"})
        assert [r.stamp_ns for r in ev.cycles] == [r.stamp_ns for r in node]
        assert [r.reason for r in ev.cycles] == [r.reason for r in node]
        assert _margins(ev.cycles) == _margins(node), method
    # sync_policy latest: the cycle runs on arrival, before the late sample (the previous one's
    # attitude): another margin at that step, the arrival order's pipeline
    latest = run_bag(bag)
    arrival = StabilityPipeline(load_params(), latest.settings.pipeline).run_messages(messages)
    assert _margins(latest.cycles) == _margins(arrival)
    differs = np.flatnonzero(np.array(_margins(latest.cycles)[1:]) != np.array(_margins(node)[1:])) + 1
    assert differs.tolist() == [LATE_STEP]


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
