"""The ground as the plane through the wheel contacts: terrain for a stack without a terrain topic.

A real stack publishes /joint_states and /imu/data, rarely a per-wheel terrain estimate. With
the platform's attitude from the IMU, the wheels' contact points follow from the joints alone,
except that where a wheel touches its rim depends on the ground's slope (the contact point is
a4 from the wheel centre along the inward surface normal: Kinematic.m's manipulated angle
θ4m = -θ1 - θ3 + sign (β_zs - pitch)). So the support plane is a fixed point:

    slopes_0 = 0;  repeat: contacts_k = contacts(joints, attitude, slopes_k) (kinematics.leg_frames)
                            plane_k   = least-squares plane z = c0 + c1 x + c2 y through contacts_k
                            slopes_{k+1} = the plane's (longitudinal, lateral) angles

in the model's gravity-aligned frame that turns with the rover (REP 103; yaw removed, the loads
do not depend on it). A change of slope moves a contact point by at most a4 times the change
(a rolling contact on the rim), so the map contracts by about a4 / (wheelbase) and converges in a
few iterations (to TOLERANCE rad). The plane's angles follow TerrainContact.msg's convention:
normal = Rx(slope_lateral) Ry(slope_longitudinal) z, so slope_longitudinal = asin(n_x) and
slope_lateral = atan2(-n_y, n_z). Every wheel is given that plane (its heights at the contacts)
and the hint CONTACT: all four wheels touch (the geometry issue's rules may lift one later).

On planar ground with four contacts (the thesis's GG1 flat and GG9 incline) the plane is the
ground itself, so the model's loads equal the terrain topic's (test_support_plane.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rover_stability.model import frames as fr
from rover_stability.model.kinematics import leg_frames
from rover_stability.model.rover_parameters import RoverParams

#: Fixed-point tolerance on the plane's angles (rad).
TOLERANCE = 1e-13
#: Iterations before giving up (each contracts by ~a4 / wheelbase; 5-8 are typical).
MAX_ITERATIONS = 50
#: TerrainContact.CONTACT.
HINT_CONTACT = 1


class SupportPlaneError(ValueError):
    """The contacts do not span a plane, or the fixed point did not converge."""


@dataclass(frozen=True)
class SupportPlaneTerrain:
    """Terrain of N samples from the support plane, physical wheel order RF, RR, LF, LR.

    ground_height: (N, 4) the plane's height at each contact, relative to the platform centre in
    the gravity-aligned frame (m; the model does not use heights with the IMU attitude);
    slope_longitudinal, slope_lateral: (N, 4) the plane's angles (rad, TerrainContact.msg);
    contact_hint: (N, 4) uint8 CONTACT; contact_points: (N, 4, 3) m, REP 103, heading frame;
    iterations: (N,) fixed-point iterations used; residual: (N,) largest distance of a contact
    from the plane (m; 0 for coplanar contacts)."""

    ground_height: np.ndarray
    slope_longitudinal: np.ndarray
    slope_lateral: np.ndarray
    contact_hint: np.ndarray
    contact_points: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray


def fit_plane(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares planes z = c0 + c1 x + c2 y through points (N, K, 3), K >= 3.

    Returns (coefficients (N, 3), unit upward normals (N, 3)). Raises SupportPlaneError when the
    points of a sample do not span a plane (collinear in x-y) or the plane is vertical."""
    p = np.asarray(points, dtype=float)
    A = np.concatenate([np.ones(p.shape[:-1] + (1,)), p[..., :2]], axis=-1)     # (N, K, 3)
    AtA = np.einsum("nki,nkj->nij", A, A)
    Atz = np.einsum("nki,nk->ni", A, p[..., 2])
    det = np.linalg.det(AtA)
    scale = np.einsum("nki,nki->n", A, A) ** 3
    bad = ~(np.abs(det) > 1e-12 * scale)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise SupportPlaneError(f"support plane: the wheel contacts of sample {i} do not span a plane")
    coef = np.linalg.solve(AtA, Atz[..., None])[..., 0]
    n = np.stack([-coef[:, 1], -coef[:, 2], np.ones(len(coef))], axis=-1)
    return coef, n / np.linalg.norm(n, axis=-1, keepdims=True)


def plane_angles(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(slope_longitudinal, slope_lateral) (N,) of unit normals (N, 3): n = Rx(lat) Ry(long) z."""
    n = np.asarray(normal, dtype=float)
    return np.arcsin(np.clip(n[:, 0], -1.0, 1.0)), np.arctan2(-n[:, 1], n[:, 2])


def contact_points(params: RoverParams, joint_position: np.ndarray, attitude: np.ndarray,
                   slope_longitudinal: np.ndarray) -> np.ndarray:
    """Wheel-ground contact points (N, 4, 3), m, REP 103 axes of the heading frame, physical wheel
    order, for joints (N, 12) (frames.JOINTS), REP attitudes (N, 3) [roll, pitch, yaw] (yaw
    ignored) and longitudinal slopes (N, 4) physical order."""
    att = fr.attitude_from_rep(np.asarray(attitude, dtype=float)).copy()
    att[:, 0] = 0.0                                           # thesis psi = yaw: heading removed
    q_legs = fr.joints_to_thesis_legs(joint_position)
    bz = fr.wheels_from_physical(np.asarray(slope_longitudinal, dtype=float))
    contact_thesis = leg_frames(params, q_legs, bz, att).contact          # (N, 4 thesis legs, 3) U
    return fr.vec_to_rep(contact_thesis[:, fr.THESIS_TO_PHYSICAL])


def support_plane_terrain(params: RoverParams, joint_position: np.ndarray, attitude: np.ndarray, *,
                          tolerance: float = TOLERANCE, max_iterations: int = MAX_ITERATIONS
                          ) -> SupportPlaneTerrain:
    """The support plane's terrain for N samples (see the module docstring).

    joint_position: (N, 12) rad (frames.JOINTS); attitude: (N, 3) REP [roll, pitch, yaw] (rad),
    the platform's attitude (from the IMU). Raises SupportPlaneError (a ValueError) when the
    contacts do not span a plane or the iteration does not converge."""
    q = np.atleast_2d(np.asarray(joint_position, dtype=float))
    att = np.atleast_2d(np.asarray(attitude, dtype=float))
    n = q.shape[0]
    slope = np.zeros(n)
    iterations = np.zeros(n, dtype=int)
    active = np.ones(n, dtype=bool)
    for k in range(1, max_iterations + 1):
        idx = np.flatnonzero(active)
        pts = contact_points(params, q[idx], att[idx], np.repeat(slope[idx, None], 4, axis=1))
        _, normal = fit_plane(pts)
        new, _ = plane_angles(normal)
        change = np.abs(new - slope[idx])
        slope[idx] = new
        iterations[idx] = k
        done = ~(change > tolerance)
        active[idx[done]] = False
        if not active.any():
            break
    else:
        i = int(np.flatnonzero(active)[0])
        raise SupportPlaneError(f"support plane: the contact angle did not converge in {max_iterations} "
                                f"iterations (sample {i})")
    slopes = np.repeat(slope[:, None], 4, axis=1)
    pts = contact_points(params, q, att, slopes)
    coef, normal = fit_plane(pts)
    long, lat = plane_angles(normal)
    height = coef[:, :1] + coef[:, 1:2] * pts[..., 0] + coef[:, 2:3] * pts[..., 1]
    residual = np.abs(pts[..., 2] - height).max(axis=1)
    return SupportPlaneTerrain(
        ground_height=height, slope_longitudinal=np.repeat(long[:, None], 4, axis=1),
        slope_lateral=np.repeat(lat[:, None], 4, axis=1),
        contact_hint=np.full((n, 4), HINT_CONTACT, dtype=np.uint8), contact_points=pts,
        iterations=iterations, residual=residual)
