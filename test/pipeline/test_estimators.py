"""The estimators with their state passed in and returned (pipeline/estimation.py, compiled in
pipeline/input_kernel.py): a block of samples gives the same bits as the same samples one call
each (how the node calls them), and the values of the plain references
(pipeline/reference/estimators.py, model/imu_mounting.py), on irregular stamps with gaps that
reset them."""
from __future__ import annotations

import numpy as np
import pytest

from rover_stability.model.imu_mounting import ImuMounting, remove_lever_arm, rotate_sample
from rover_stability.pipeline import input_kernel as kern
from rover_stability.pipeline.estimation import (
    AngularFilterState,
    ImuFrameSample,
    JointFilterState,
    imu_constants,
    imu_frames,
    imu_raw,
    joint_accelerations,
)
from rover_stability.pipeline.reference.estimators import (
    AngularAccelerationEstimator,
    JointAccelerationEstimator,
    imu_in_heading_frame_numpy,
)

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


MOUNTINGS = [ImuMounting(), ImuMounting(rpy=(0.1, -0.2, 2.5)),
             ImuMounting(xyz=(0.12, -0.05, 0.2), rpy=(0.3, 0.1, -0.4))]


@pytest.mark.parametrize("mounting", MOUNTINGS, ids=["identity", "rotated", "rotated-offset"])
def test_imu_frames_block_equals_one_at_a_time_and_the_reference(mounting: ImuMounting) -> None:
    """The compiled IMU step (mounting, heading frame, angular acceleration, lever arm) over a
    recording equals it one sample per call bit for bit, and the plain numpy formulation
    (reference.imu_in_heading_frame_numpy after imu_mounting.rotate_sample, the per-sample
    angular estimator, imu_mounting.remove_lever_arm) to 1e-12 relative (the float operations
    are ordered differently: numpy's matrix products); refused samples leave the state alone."""
    rng = np.random.default_rng(7)
    n, g, tol, max_gap = 150, 3.63, 1e-3, 0.5
    ns = _stamps(rng, n)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    q *= 1.0 + rng.normal(size=(n, 1)) * 1e-4
    w, f = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 5.0
    cov0 = np.zeros(n)
    cov0[10] = -1.0
    w[20, 1] = np.nan
    f[30, 2] = np.inf
    q[50] *= 1.01
    q[60] = 0.0
    q[70, 0] = np.nan
    refused = {10: kern.IMU_NO_ORIENTATION, 20: kern.IMU_ANGULAR_VELOCITY_NOT_FINITE,
               30: kern.IMU_LINEAR_ACCELERATION_NOT_FINITE, 50: kern.IMU_QUATERNION_NOT_UNIT,
               60: kern.IMU_QUATERNION_ZERO, 70: kern.IMU_QUATERNION_NOT_FINITE}
    raw = imu_raw(q, cov0, w, f)
    const = imu_constants(mounting, g, tol, max_gap)
    block, status, end = imu_frames(ns, raw, const, AngularFilterState())
    state = AngularFilterState()
    for k in range(n):
        row, st, state = imu_frames(ns[k:k + 1], raw[k:k + 1], const, state)
        np.testing.assert_array_equal(row[0], block[k])            # bit for bit, NaN alike
        assert st[0] == status[k]
    np.testing.assert_array_equal(state.ints, end.ints)
    np.testing.assert_array_equal(state.floats, end.floats)
    assert {k: int(status[k]) for k in np.flatnonzero(status != kern.IMU_OK)} == refused
    ref = AngularAccelerationEstimator(max_gap)
    for k in np.flatnonzero(status == kern.IMU_OK).tolist():
        qm, wm, fm = rotate_sample(mounting, q[k], w[k], f[k]) if not mounting.is_identity else (q[k], w[k], f[k])
        frame = imu_in_heading_frame_numpy(qm, wm, fm, g, tol)
        alpha = ref.update(int(ns[k]), frame)
        lin = remove_lever_arm(frame.linear_acceleration, frame.angular_velocity, alpha,
                               frame.rotation @ mounting.lever_arm)
        got = ImuFrameSample(block[k])
        for name, expected in (("rotation", frame.rotation), ("attitude", frame.attitude),
                               ("angular_velocity_world", frame.angular_velocity_world), ("heading", frame.heading),
                               ("angular_velocity", frame.angular_velocity), ("linear_acceleration", lin),
                               ("angular_acceleration", alpha)):
            np.testing.assert_allclose(getattr(got, name), expected, rtol=1e-12, atol=1e-12, err_msg=f"{name} {k}")
    alpha = block[:, kern.I_ANGULAR_ACCELERATION:kern.I_ANGULAR_ACCELERATION + 3]
    assert not alpha[[0, 40, 90]].any() and alpha[[1, 41, 91]].any()     # restarts after the gaps
