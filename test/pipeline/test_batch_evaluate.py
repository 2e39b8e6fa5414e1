"""Batch evaluation (pipeline/batch.py, evaluate's default) equals the per-cycle pipeline
(StabilityPipeline.run_messages, evaluate --method cycle: the node's code path) on the same
messages: every column of the results table and every field of every output message
(results/messages.py's value functions, generic: whatever fields they produce), bit for bit.

The per-cycle side is the real per-cycle pipeline, unchanged. Default run: Example 1 (physical)
and the last case (thesis convention), plus irregular bags (gaps that restart the
estimators, a stale IMU, the support plane, a mounted IMU, messages the pipeline refuses, a
joint state outside the joint limits) with the peer-criterion and WARN-early settings; the
other 58 bag-convention pairs are marked exhaustive. There is no fallback: the batch path runs
on every one of them (assert_same_evaluation checks it).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import REPO_ROOT

from rover_stability.bag import bag_io
from rover_stability.results import messages as outputs
from rover_stability.tools.evaluate import run_bag

THESIS = REPO_ROOT / "bags" / "thesis"
BAGS = sorted(p.name for p in THESIS.iterdir() if (p / "metadata.yaml").is_file())
#: In the default run (Example 1 physical, the last case thesis: both conventions, two cases); the other
#: 58 are marked exhaustive.
REPRESENTATIVE = (("case04_test3", "physical"), ("case10_test3", "thesis"))
#: Bit for bit: the batch runs the node's own stage functions (issue 19), so every float is equal.
TOL = 0.0
CASES = [pytest.param(b, conv, id=f"{b}-{conv}", marks=() if (b, conv) in REPRESENTATIVE else pytest.mark.exhaustive)
         for b in BAGS for conv in ("physical", "thesis")]


def _close(a: Any, b: Any, where: str) -> None:
    """Strings, ints and bools equal; floats equal to TOL relative to max(1, |b|), with the same
    NaN and infinity pattern."""
    if isinstance(b, (str, tuple, list)) and (not b or isinstance(b[0] if isinstance(b, (tuple, list)) else b, str)):
        assert a == b, where
        return
    x, y = np.asarray(a), np.asarray(b)
    assert x.shape == y.shape, where
    if y.dtype.kind in "OUS" or x.dtype.kind in "OUS":          # text columns and string arrays
        assert x.tolist() == y.tolist(), where
        return
    if y.dtype.kind in "biu" or x.dtype.kind in "biu":
        assert np.array_equal(x, y), where
        return
    x, y = x.astype(float), y.astype(float)
    assert np.array_equal(np.isnan(x), np.isnan(y)), where
    inf = np.isinf(y)
    assert np.array_equal(np.isinf(x), inf) and np.array_equal(x[inf], y[inf]), where
    fin = np.isfinite(y)
    err = np.abs(x[fin] - y[fin]) / np.maximum(1.0, np.abs(y[fin]))
    assert err.size == 0 or float(err.max()) <= TOL, (where, float(err.max()))


def assert_same_evaluation(batch: Any, cycle: Any) -> None:
    assert batch.method == "batch" and cycle.method == "cycle"
    tb, tc = batch.table(), cycle.table()
    assert tb.columns == tc.columns
    for name in tc.columns:                                  # every column, whatever they are
        _close(tb.column(name), tc.column(name), f"column {name}")
    for part in tc.decomposition or {}:
        _close(tb.decomposition[part], tc.decomposition[part], f"decomposition {part}")
    settings = outputs.OutputSettings(cycle.convention, tuple(cycle.settings.joint_names),
                                      cycle.settings.pipeline.criterion_name)
    assert len(batch.cycles) == len(cycle.cycles)
    for i, (a, b) in enumerate(zip(batch.cycles, cycle.cycles)):
        assert (a.stamp_ns, a.level, a.reason) == (b.stamp_ns, b.level, b.reason), i
        _close(a.time_to_tip, b.time_to_tip, f"cycle {i} time_to_tip")
        ma, mb = outputs.cycle_values(a, settings), outputs.cycle_values(b, settings)
        assert [k for k, _ in ma] == [k for k, _ in mb], i
        for (key, va), (_, vb) in zip(ma, mb):               # every field of every message
            assert len(va) == len(vb)
            for f, (x, y) in enumerate(zip(va, vb)):
                _close(x, y, f"cycle {i} {key} field {f}")


@pytest.mark.parametrize(("bag", "convention"), CASES)
def test_batch_equals_cycle_by_cycle_on_thesis_bags(bag: str, convention: str) -> None:
    batch = run_bag(THESIS / bag, convention=convention)
    cycle = run_bag(THESIS / bag, convention=convention, method="cycle")
    assert batch.levels()["UNKNOWN"] == 1                    # the first cycle: no joint acceleration yet
    assert_same_evaluation(batch, cycle)


def _irregular_bag(path: Path, *, refuse: bool = False, beyond: bool = False) -> None:
    """Example 1 from 108 s with: a 0.6 s gap in every topic (the joint-acceleration estimator
    restarts), 0.35 s without IMU (stale: UNKNOWN), terrain every second step only; with refuse,
    inputs the pipeline refuses (_refused); with beyond,
    one outside the joint limits (the model refuses it: UNKNOWN in the batch too)."""
    from rover_stability.bag.thesis_bags import slice_series
    from rover_stability.model.rover_parameters import load_params
    from rover_stability.scenarios.thesis_scenarios import generate, get_scenario

    series = slice_series(generate(get_scenario(4, 3), load_params(), 50.0), 108.0, 118.0)
    msgs = []
    for kind, ns, msg in bag_io.scenario_messages(series):
        t = (ns - bag_io.SCENARIO_EPOCH_NS) / 1e9 - 108.0
        if 3.0 < t < 3.6:
            continue                                         # the gap
        if kind == "imu" and 6.0 < t < 6.35:
            continue                                         # stale IMU
        if kind == "terrain" and round(t * 50) % 2:
            continue
        if refuse:
            msg = _refused(kind, t, ns, msg, msgs)
        if beyond and kind == "joint_states" and abs(t - 5.0) < 1e-9:
            msg.position[6] = math.pi                        # shoulder_lf: outside its limits
        msgs.append((kind, ns, msg))
    qos = [bag_io.input_qos()]
    topics = [(kind, *bag_io.INPUT_TOPICS[kind], qos) for kind in bag_io.STEP_ORDER]
    bag_io.write_bag(path, topics, msgs)


@pytest.mark.parametrize("overrides", [
    {}, {"convention": "thesis"},
    {"criterion": "dynamic_margin", "time_to_tip_warn": 3.0, "level_min_duration": 0.1},
    {"criterion": "force_angle", "time_to_tip_order": 2, "joint_accel_time_constant": 0.0},
    pytest.param({"terrain_source": "support_plane"}, marks=pytest.mark.exhaustive), {"terrain_timeout": 0.01},
    {"imu_mounting_xyz": [0.12, -0.05, 0.2], "imu_mounting_rpy": [0.02, -0.01, 0.4]},
], ids=["default", "thesis", "dynamic-warn-early", "force-angle-quadratic", "support-plane",
        "auto-topic-and-plane", "mounted-imu"])
def test_batch_equals_cycle_by_cycle_on_irregular_inputs(tmp_path: Path, overrides: dict[str, Any]) -> None:
    bag = tmp_path / "irregular"
    _irregular_bag(bag)
    batch = run_bag(bag, overrides=overrides)
    cycle = run_bag(bag, overrides=overrides, method="cycle")
    reasons = {c.reason.split(" (")[0] for c in cycle.cycles if c.level == 3}
    assert "estimating joint accelerations" in reasons       # first cycle and the restart after the gap
    assert any(r.startswith("imu older than") for r in reasons)
    assert_same_evaluation(batch, cycle)
    if overrides.get("terrain_source") == "support_plane":
        want = {"support_plane"}
    elif "terrain_timeout" in overrides:                     # every second step: the topic is stale
        want = {"topic", "support_plane"}
    else:
        want = {"topic"}
    assert {c.terrain_source for c in cycle.cycles if c.level != 3} == want


def _refused(kind: str, t: float, ns: int, msg: Any, msgs: list) -> Any:
    """The message at t (s from the slice's start), made one the pipeline refuses where the bag
    has one: a non-finite position, a renamed joint, a repeated stamp (joint states, IMU), an IMU
    without orientation, with a non-unit quaternion, with a non-finite rate, terrain with a
    non-finite height and with a bad contact hint."""
    import copy

    def at(x: float) -> bool:
        return abs(t - x) < 1e-9

    if kind == "joint_states":
        if at(8.0):
            msg.position[3] = math.nan
        elif at(8.5):
            msg.name = ["other", *msg.name[1:]]
        elif at(8.7):
            msgs.append((kind, ns, copy.deepcopy(msg)))
    elif kind == "imu":
        if at(7.0):
            msg.orientation_covariance[0] = -1.0
        elif at(7.2):
            msg.orientation.w = 1.2
        elif at(7.4):
            msg.angular_velocity.x = math.nan
        elif at(7.6):
            msgs.append((kind, ns, copy.deepcopy(msg)))
    elif kind == "terrain":
        if at(9.0):
            msg.ground_height[1] = math.nan
        elif at(9.2):
            msg.contact_hint[2] = 3
    return msg


@pytest.mark.parametrize("overrides", [{}, pytest.param({"terrain_source": "topic"}, marks=pytest.mark.exhaustive)],
                         ids=["auto", "topic"])
def test_refused_inputs_stay_in_the_batch(tmp_path: Path, overrides: dict[str, Any]) -> None:
    bag = tmp_path / "refused"
    _irregular_bag(bag, refuse=True)
    batch = run_bag(bag, overrides=overrides)
    cycle = run_bag(bag, overrides=overrides, method="cycle")
    reasons = " | ".join(c.reason for c in cycle.cycles)
    for text in ("joint_states position of joint 'conjunctional_l' is not finite",
                 "joint_states lacks joint 'differential_r'", "joint_states stamp went backwards",
                 "imu has no orientation", "imu orientation quaternion is not unit",
                 "imu angular_velocity is not finite", "imu stamp went backwards"):
        assert text in reasons, text
    if overrides:                                            # the topic alone: its refusals show
        assert "terrain ground_height is not finite at wheel rr" in reasons
        assert "terrain contact_hint must be 0, 1 or 2, got 3 at wheel lf" in reasons
    assert_same_evaluation(batch, cycle)                     # (the batch path ran: asserted there)


def test_a_cycle_the_model_refuses_stays_in_the_batch(tmp_path: Path) -> None:
    bag = tmp_path / "beyond"
    _irregular_bag(bag, beyond=True)
    batch = run_bag(bag)
    cycle = run_bag(bag, method="cycle")
    refused = [c for c in cycle.cycles if c.reason.startswith("shoulder_lf at 3.142 rad outside")]
    assert len(refused) == 1 and refused[0].level == 3
    assert_same_evaluation(batch, cycle)                     # (the batch path ran: asserted there)
