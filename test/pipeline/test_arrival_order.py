"""evaluate follows the node's arrival order (issue 19 review, items 1 and 2): a recording's
messages reach a node in log-time order, and the node's stamp guard refuses a stamp not after
the last one it accepted, its buffers hold what has arrived, a jump back in time drops its maps.
On bags whose log order is not their stamp order (a late IMU, terrain or joint state; a bag that
loops with its map and odometry), evaluate's batch equals its per-cycle pipeline, and both equal
the node's stand-in: one StabilityPipeline fed the bag's messages in the order the test sorts
them by their log times (the per-cycle pipeline the replay test ties to the node byte for byte).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from bag_helpers import MS, write_late_bag
from test_batch_evaluate import assert_same_evaluation

from rover_stability.pipeline.payloads import payload_of
from rover_stability.pipeline.stability_pipeline import StabilityPipeline
from rover_stability.tools.evaluate import run_bag

#: the kinds' rank at equal log times (a joint state runs the cycle: its inputs first)
RANK = {"imu": 0, "terrain": 0, "grid_map": 0, "odometry": 0, "joint_states": 1}


def _step_ns(written: list[tuple[int, str, int, Any]], k: int) -> int:
    """The stamp of step k (its joint state's)."""
    return sorted(ns for _log, kind, ns, _m in written if kind == "joint_states")[k]


def _node_order(written: list[tuple[int, str, int, Any]]) -> list[tuple[str, int, dict[str, Any]]]:
    """The messages as a node subscribed to the recording receives them: by log time, a joint
    state after the inputs logged with it, otherwise as written (Python's stable sort)."""
    ordered = sorted(written, key=lambda m: (m[0], RANK[m[1]]))
    return [(kind, ns, payload_of(kind, msg)) for _log, kind, ns, msg in ordered]


def test_late_messages_are_taken_in_arrival_order(tmp_path: Path) -> None:
    bag = tmp_path / "late"
    written = write_late_bag(bag)
    batch = run_bag(bag)
    cycle = run_bag(bag, method="cycle")
    assert_same_evaluation(batch, cycle)
    p = StabilityPipeline(cycle.settings.rover, cycle.settings.pipeline)
    node = p.run_messages(_node_order(written))
    assert [(r.stamp_ns, r.level, r.reason) for r in node] == [(c.stamp_ns, c.level, c.reason) for c in cycle.cycles]
    for r, c in zip(node, batch.cycles):
        if r.output is not None:
            assert c.output is not None
            np.testing.assert_array_equal(c.output.margin_min_per_weight, r.output.margin_min_per_weight)
            np.testing.assert_array_equal(c.model_input.angular_acceleration, r.model_input.angular_acceleration)
    # the cycles in arrival order: step 61's joint state before step 60's, which is refused
    stamps = [ns for _log, kind, ns, _m in sorted(written, key=lambda m: (m[0], RANK[m[1]])) if kind == "joint_states"]
    assert [c.stamp_ns for c in batch.cycles] == stamps and stamps != sorted(stamps)
    reasons = [c.reason for c in batch.cycles]
    assert sum(r.startswith("joint_states stamp went backwards") for r in reasons) == 1
    # the IMU of step 30 and its copy are refused behind step 31's: step 31's cycle selects the
    # refusal the guard records at that stamp; the late terrain likewise at step 51, where the
    # support plane stands in (terrain_source auto)
    assert sum(r.startswith("imu stamp went backwards") for r in reasons) == 1
    plane = [c.stamp_ns for c in batch.cycles if c.terrain_source == "support_plane"]
    assert plane == [next(ns for _log, kind, ns, _m in written if kind == "terrain" and ns > _step_ns(written, 50))]
    assert sum(c.level != 3 for c in batch.cycles) == len(reasons) - 3


def test_a_looping_map_bag(tmp_path: Path) -> None:
    """A bag with an elevation map and odometry (terrain_source grid_map) recorded twice with the
    same stamps, the second time without its first three maps and odometries: at the jump the
    node drops its maps, so the second loop starts without a map (UNKNOWN) until its own first
    one arrives; the batch, the per-cycle pipeline and the node's stand-in agree cycle by cycle."""
    from grid_map_helpers import bag_messages, map_messages, windowed, write_map_bag

    from rover_stability.bag.typestore import typestore

    once = map_messages(windowed(bag_messages(1, 1), ((10.0, 11.0),)), 1, 1, res=0.05)
    first = min(ns for _k, ns, _p in once)
    span = max(ns for _k, ns, _p in once) - first + 20 * MS
    maps = sorted({ns for kind, ns, _p in once if kind == "grid_map"})
    again = [m for m in once if not (m[0] in ("grid_map", "odometry") and m[1] in maps[:3])]
    messages = once + again
    log = [ns for _k, ns, _p in once] + [ns + span for _k, ns, _p in again]
    bag = tmp_path / "loop"
    write_map_bag(bag, messages, typestore(), log)
    overrides = {"terrain_source": "grid_map", "time_jump_tolerance": 0.5}
    batch = run_bag(bag, overrides=overrides)
    cycle = run_bag(bag, overrides=overrides, method="cycle")
    assert_same_evaluation(batch, cycle)
    order = sorted(range(len(messages)), key=lambda i: (log[i], RANK[messages[i][0]]))
    p = StabilityPipeline(cycle.settings.rover, cycle.settings.pipeline)
    node = p.run_messages([messages[i] for i in order])
    assert p.time_jumps.count == 1
    assert [(r.stamp_ns, r.level, r.reason, r.terrain_source) for r in node] == [
        (c.stamp_ns, c.level, c.reason, c.terrain_source) for c in batch.cycles]
    for r, c in zip(node, batch.cycles):
        if r.output is not None:
            assert c.output is not None
            np.testing.assert_array_equal(c.output.margin_min_per_weight, r.output.margin_min_per_weight)
    n = sum(kind == "joint_states" for kind, _ns, _p in once)
    second = batch.cycles[n:]
    waiting = [c for c in second if c.stamp_ns < maps[3]]
    assert waiting and all(c.level == 3 and "no grid_map received" in c.reason for c in waiting)
    assert all(c.level != 3 for c in second if c.stamp_ns >= maps[3] + 20 * MS)
