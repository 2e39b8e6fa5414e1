"""IMU mounting (model/imu_mounting.py): a sample of an IMU rotated and offset on the platform,
made here with scipy's Rotation (an independent implementation) and the rigid-body lever-arm
kinematics, comes back to the platform's orientation, rate and specific force to 1e-12."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rover_stability.model import imu_mounting as im


def test_rpy_is_the_urdf_convention():
    rng = np.random.default_rng(5)
    for rpy in rng.uniform(-3, 3, (50, 3)):
        expect = Rotation.from_euler("ZYX", rpy[::-1]).as_matrix()         # Rz(yaw) Ry(pitch) Rx(roll)
        np.testing.assert_allclose(im.rpy_matrix(*rpy), expect, atol=1e-14)
        np.testing.assert_allclose(im.quaternion_to_matrix(im.matrix_to_quaternion(expect)), expect, atol=1e-14)


def test_round_trip_of_a_mounted_imu():
    rng = np.random.default_rng(13)
    for _ in range(200):
        mount = im.ImuMounting(xyz=tuple(rng.uniform(-0.4, 0.4, 3)), rpy=tuple(rng.uniform(-3, 3, 3)))
        R_pi = Rotation.from_euler("ZYX", mount.rpy[::-1])
        R_wp = Rotation.from_quat(rng.normal(size=4))
        w_p, wd_p, f_p = rng.normal(0, 1.5, 3), rng.normal(0, 3, 3), rng.normal(0, 5, 3)
        r = np.array(mount.xyz)
        # what the IMU at r with axes R_PI measures
        f_at_imu = f_p + np.cross(wd_p, r) + np.cross(w_p, np.cross(w_p, r))
        q_wi = (R_wp * R_pi).as_quat()
        w_i = R_pi.inv().apply(w_p)
        f_i = R_pi.inv().apply(f_at_imu)
        q, w, f = im.rotate_sample(mount, q_wi, w_i, f_i)
        np.testing.assert_allclose(im.quaternion_to_matrix(q), R_wp.as_matrix(), atol=1e-12)
        np.testing.assert_allclose(w, w_p, atol=1e-12)
        np.testing.assert_allclose(im.remove_lever_arm(f, w, wd_p, mount.lever_arm), f_p, atol=1e-12)


def test_mounting_validation():
    assert im.ImuMounting().is_identity
    with pytest.raises(ValueError, match="imu_mounting_xyz"):
        im.ImuMounting(xyz=(0.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="imu_mounting_rpy"):
        im.ImuMounting(rpy=(0.0, 0.0))
