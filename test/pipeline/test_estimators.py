"""The estimators with their state passed in and returned (pipeline/estimation.py): a block of
samples gives the same bits as the same samples one call each (how the node calls them), and
the values of the plain per-sample reference (pipeline/reference/estimators.py), on irregular
stamps with gaps that reset them."""
from __future__ import annotations

import numpy as np
import pytest

from rover_stability.pipeline.estimation import (
    AngularFilterState,
    ImuFrameSample,
    JointFilterState,
    angular_accelerations,
    imu_in_heading_frame_numpy,
    joint_accelerations,
)
from rover_stability.pipeline.reference.estimators import AngularAccelerationEstimator, JointAccelerationEstimator

S = 1_000_000_000


def _stamps(rng: np.random.Generator, n: int) -> np.ndarray:
    dt = rng.uniform(0.005, 0.03, n) * S
    dt[[40, 41, 90]] = [0.7 * S, 0.01 * S, 2.0 * S]          # gaps above max_stamp_gap
    return (1_700_000_000 * S + np.cumsum(dt)).astype(np.int64)


@pytest.mark.parametrize("tau", [0.0, 0.02])
def test_joint_filter_block_equals_one_at_a_time_and_the_reference(tau: float) -> None:
    rng = np.random.default_rng(20261222)
    ns = _stamps(rng, 150)
    v = np.cumsum(rng.normal(0.0, 0.1, (150, 12)), axis=0)
    block, gap_block, end = joint_accelerations(ns, v, JointFilterState(), time_constant=tau, max_gap=0.5)
    state = JointFilterState()
    rows, gaps = [], []
    for k in range(150):
        a, g, state = joint_accelerations(ns[k:k + 1], v[k:k + 1], state, time_constant=tau, max_gap=0.5)
        rows.append(a[0])
        gaps.append(g[0])
    np.testing.assert_array_equal(np.array(rows), block)            # bit for bit, NaN rows alike
    np.testing.assert_array_equal(np.array(gaps), gap_block)
    assert state.last_ns == end.last_ns and np.array_equal(state.acceleration, end.acceleration)
    ref = JointAccelerationEstimator(tau, 0.5)
    for k in range(150):
        a, note = ref.update(int(ns[k]), v[k])
        if a is None:
            assert np.isnan(block[k]).all() and (note == "first joint state") == np.isnan(gap_block[k]), k
        else:
            np.testing.assert_array_equal(a, block[k])
    assert np.isnan(block[[0, 40, 90], 0]).all() and np.isfinite(block[[1, 41, 91], 0]).all()
    assert gap_block[40] == pytest.approx(0.7) and np.isnan(gap_block[0])


def test_angular_acceleration_block_equals_one_at_a_time_and_the_reference() -> None:
    rng = np.random.default_rng(7)
    n = 150
    ns = _stamps(rng, n)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    frame = imu_in_heading_frame_numpy(q, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), 3.63, 1e-3)
    block, end = angular_accelerations(ns, frame.angular_velocity_world, frame.heading, AngularFilterState(),
                                       max_gap=0.5)
    state = AngularFilterState()
    rows = []
    for k in range(n):
        a, state = angular_accelerations(ns[k:k + 1], frame.angular_velocity_world[k:k + 1], frame.heading[k:k + 1],
                                         state, max_gap=0.5)
        rows.append(a[0])
    np.testing.assert_array_equal(np.array(rows), block)
    assert state.last_ns == end.last_ns
    ref = AngularAccelerationEstimator(0.5)
    for k in range(n):
        sample = ImuFrameSample(rotation=frame.rotation[k], attitude=frame.attitude[k],
                           angular_velocity_world=frame.angular_velocity_world[k], heading=frame.heading[k],
                           angular_velocity=frame.angular_velocity[k], linear_acceleration=frame.linear_acceleration[k])
        np.testing.assert_allclose(ref.update(int(ns[k]), sample), block[k], rtol=1e-12, atol=1e-12)
    assert not block[[0, 40, 90]].any() and block[[1, 41, 91]].any()
