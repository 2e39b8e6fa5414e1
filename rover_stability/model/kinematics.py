"""Forward kinematics of the four legs (thesis ch. 2, Kinematic.m, DHtransformation.m).

Frames are the thesis's: the universal frame U is gravity-aligned at the platform centre with
x_U up, y_U forward, z_U to the thesis's "right" (the physical left). Leg order is the thesis's
(RF, RR, LF, LR in its labels; see frames.py). All arrays carry a leading sample axis N.

Each leg's chain has frames 0..4: frame 0 is the platform base frame (O_0R for the thesis's R
legs, O_0L = O_0R rotated by A_OR_OL = diag(1, -1, -1) for its L legs), frames 1..4 follow the
DH table (joint j turns about z_{j-1}). Frame 3's origin is the wheel centre and frame 4's origin
the wheel-ground contact point: the wheel "joint" angle used for the geometry is the
manipulated angle of Kinematic.m, theta4 = -theta1 - theta3 + sign (beta_zs - pitch), which
points x4 along the local surface normal (inwards), so that the contact point lies a4 below the
wheel centre along the normal. The wheel's spin (its real theta4) enters only the dynamics.

Implementation: `leg_frames` computes in component-first, sample-last arrays (vec3.py) and hands
out sample-first views of them; the chain's rotation products are elementwise sums in index order.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rover_stability.model import vec3
from rover_stability.model.frames import THESIS_LEG_SIGN
from rover_stability.model.rover_parameters import RoverParams

#: Rotation from O_0L to O_0R (thesis eq. 2.46): diag(1, -1, -1).
R_OR_OL: np.ndarray = np.diag([1.0, -1.0, -1.0])

#: Column signs of each thesis leg's base rotation: A_U_OR for the R legs, A_U_OR R_OR_OL (columns
#: y and z negated) for the L legs; (1, 3, 4, 1) to multiply a component-first (3, 3, 1, N) matrix.
_BASE_COLUMN_SIGN: np.ndarray = np.stack([np.ones(4), THESIS_LEG_SIGN, THESIS_LEG_SIGN])[None, :, :, None]

#: Elementary rotations as constant patterns, rot = C_cos cos(t) + C_sin sin(t) + C_one (every
#: entry is exactly c, s, -s, 0 or 1): (3 axes x, y, z; 3 patterns cos, sin, one; 3, 3).
_ROT_PATTERNS: np.ndarray = np.array([
    [np.diag([0.0, 1.0, 1.0]), [[0, 0, 0], [0, 0, -1], [0, 1, 0]], np.diag([1.0, 0.0, 0.0])],
    [np.diag([1.0, 0.0, 1.0]), [[0, 0, 1], [0, 0, 0], [-1, 0, 0]], np.diag([0.0, 1.0, 0.0])],
    [np.diag([1.0, 1.0, 0.0]), [[0, -1, 0], [1, 0, 0], [0, 0, 0]], np.diag([0.0, 0.0, 1.0])],
], dtype=float)


def _rot(t: np.ndarray, axis: int) -> np.ndarray:
    """Rotations about axis 0/1/2 (x/y/z) by angles t (...,) -> (..., 3, 3)."""
    t = np.asarray(t, dtype=float)
    cc, cs, c1 = (vec3.aos_mat(m.reshape((3, 3) + (1,) * t.ndim)) for m in _ROT_PATTERNS[axis])
    return np.cos(t)[..., None, None] * cc + np.sin(t)[..., None, None] * cs + c1


def rot_x(t: np.ndarray) -> np.ndarray:
    """Rotations about x by angles t (...,) -> (..., 3, 3)."""
    return _rot(t, 0)


def rot_y(t: np.ndarray) -> np.ndarray:
    """Rotations about y by angles t (...,) -> (..., 3, 3)."""
    return _rot(t, 1)


def rot_z(t: np.ndarray) -> np.ndarray:
    """Rotations about z by angles t (...,) -> (..., 3, 3)."""
    return _rot(t, 2)


#: _ROT_PATTERNS as (3 patterns, 3 axes, 3, 3, 1) for `attitude_rotation_soa`.
_ATT_PATTERNS: np.ndarray = _ROT_PATTERNS.transpose(1, 0, 2, 3)[..., None]


def _real_or_complex(x: np.ndarray) -> np.ndarray:
    """x as a float array, or as a complex one when it is complex (the complex-step derivative of
    advisor/sensitivity.py runs the kinematics and dynamics with complex joints and attitudes)."""
    a = np.asarray(x)
    return a if np.iscomplexobj(a) else a.astype(float, copy=False)


def attitude_rotation_soa(attitude: np.ndarray) -> np.ndarray:
    """A_U_OR = roty(phi) rotz(theta) rotx(psi) for thesis attitudes [psi, phi, theta] (N, 3),
    component-first: (3, 3, N) (complex for complex attitudes)."""
    att = vec3.soa(_real_or_complex(attitude))[:, None, None]               # (3, 1, 1, N)
    cc, cs, c1 = _ATT_PATTERNS
    rxyz = np.cos(att) * cc + np.sin(att) * cs + c1                        # (3 axes, 3, 3, N)
    return vec3.matmul(vec3.matmul(rxyz[1], rxyz[2]), rxyz[0])


def attitude_rotation(attitude: np.ndarray) -> np.ndarray:
    """A_U_OR for thesis attitudes [psi, phi, theta] (..., 3) -> (..., 3, 3).

    A_U_OR = roty(phi) rotz(theta) rotx(psi) (Processes.m): maps O_0R coordinates to U.
    """
    att = np.asarray(attitude, dtype=float)
    lead = att.shape[:-1]
    R = attitude_rotation_soa(att.reshape(-1, 3))
    return vec3.aos_mat(R).reshape(lead + (3, 3))


def surface_normals(slope_zs: np.ndarray, slope_ys: np.ndarray) -> np.ndarray:
    """Unit outward surface normals in U, (..., 4) angles -> (..., 4, 3).

    The surface frame is A_U_S = roty(beta_ys) rotz(beta_zs) (Inertial11: AU_SRF reduces to
    AWRF_SRF); the normal force acts along its x axis.
    """
    return np.stack(list(surface_normals_soa(slope_zs, slope_ys)), axis=-1)


def surface_normals_soa(slope_zs: np.ndarray, slope_ys: np.ndarray) -> np.ndarray:
    """`surface_normals` for angles of any shape S (e.g. sample-last (4, N)) -> (3,) + S."""
    bz, by = np.asarray(slope_zs, float), np.asarray(slope_ys, float)
    cz, sz, cy, sy = np.cos(bz), np.sin(bz), np.cos(by), np.sin(by)
    out = np.empty((3,) + bz.shape)
    np.multiply(cy, cz, out=out[0])
    out[1] = sz
    np.multiply(-sy, cz, out=out[2])
    return out


@dataclass(frozen=True)
class LegFrames:
    """Frames of the four legs in U (thesis axes), per sample.

    R: (N, 4, 5, 3, 3) rotation of frame j (0..4) of each leg in U.
    o: (N, 4, 5, 3) origin of frame j in U (m); o[..., 0, :] is the platform centre (0).
    com: (N, 4, 5, 3) centre of mass of link j in U (m) (links 0..2 repeat per leg).
    theta: (N, 4, 4) joint angles used for the geometry (with theta3 offset, manipulated theta4).
    (leg_frames hands out views of component-first, sample-last arrays: vec3.soa_mat(R),
    vec3.soa(o), vec3.soa(com) are contiguous (3, 3, 4, 5, N), (3, 4, 5, N), (3, 4, 5, N).)
    """

    R: np.ndarray
    o: np.ndarray
    com: np.ndarray
    theta: np.ndarray

    @property
    def contact(self) -> np.ndarray:
        """Wheel-ground contact points in U (N, 4, 3), metres."""
        return self.o[:, :, 4]

    @property
    def wheel_centre(self) -> np.ndarray:
        """Wheel centres in U (N, 4, 3), metres."""
        return self.o[:, :, 3]


@vec3.per_params
def _dh_constants(params: RoverParams) -> tuple[np.ndarray, ...]:
    """Per joint j (axis of length 4), for the DH rotation rotz(theta) rotx(alpha) =
    [[ct, -st ca, st sa], [st, ct ca, -ct sa], [0, sa, ca]]: the factors (-ca, sa) of st and
    (ca, -sa) of ct in rows 0 and 1, columns 1 and 2, and row 2 (0, sa, ca), shaped to broadcast
    against (4 legs, 4 joints, N); and a, d (4, 1)."""
    ca, sa = np.cos(params.alpha), np.sin(params.alpha)
    f_st = np.array([-ca, sa])[:, None, :, None]
    f_ct = np.array([ca, -sa])[:, None, :, None]
    row2 = np.array([np.zeros(4), sa, ca])[:, None, :, None]
    return f_st, f_ct, row2, params.a[:, None], params.d[:, None]


def _dh_rotations(params: RoverParams, theta: np.ndarray) -> np.ndarray:
    """DH rotations rotz(theta) rotx(alpha) (3, 3, 4, 4, N) for joint angles theta (4, 4, N);
    every entry one product (or a constant), as DHtransformation.m computes it."""
    f_st, f_ct, row2, _, _ = _dh_constants(params)
    ct, st = np.cos(theta), np.sin(theta)
    local = np.empty((3, 3) + theta.shape, dtype=theta.dtype)
    local[0, 0] = ct
    local[1, 0] = st
    np.multiply(st, f_st, out=local[0, 1:])
    np.multiply(ct, f_ct, out=local[1, 1:])
    local[2] = row2
    return local


@vec3.per_params
def _rc(params: RoverParams) -> np.ndarray:
    """Centres of mass of the links in their DH frames, component-first (3, 1, 5, 1)."""
    return np.ascontiguousarray(params.rc.T)[:, None, :, None]


def leg_frames(params: RoverParams, q_legs: np.ndarray, slope_zs: np.ndarray,
               attitude: np.ndarray) -> LegFrames:
    """Forward kinematics of the four legs.

    q_legs: (N, 4, 4) joint angles per thesis leg [theta1, theta2, theta3, theta4 (unused here)].
    slope_zs: (N, 4) longitudinal surface angle beta_zs under each wheel (rad).
    attitude: (N, 3) thesis attitude [psi, phi, theta] (rad).
    """
    attitude = np.asarray(attitude, dtype=float)
    q = np.asarray(q_legs, dtype=float).transpose(1, 2, 0)          # (4 legs, 4 joints, N)
    bz = np.asarray(slope_zs, dtype=float).T                        # (4, N)
    R, o, com, theta = frames_soa(params, q, bz, attitude[:, 2], attitude_rotation_soa(attitude))
    assert com is not None
    return LegFrames(R=vec3.aos_mat(R), o=vec3.aos(o), com=vec3.aos(com), theta=theta.transpose(2, 0, 1))


def frames_soa(params: RoverParams, q: np.ndarray, bz: np.ndarray, pitch: np.ndarray,
               base: np.ndarray, centres: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
    """`leg_frames` on component-first, sample-last arrays: joints q (4 legs, 4 joints, N),
    slopes bz (4, N), pitch theta (N,) and A_U_OR (3, 3, N) (attitude_rotation_soa). Returns
    R (3, 3, 4, 5, N), o and com (3, 4, 5, N) (com None unless `centres`) and theta (4, 4, N).

    DH (DHtransformation.m): frame j+1 = frame j rotz(theta_j) transz(d_j) transx(a_j) rotx(alpha_j),
    so R_{j+1} = R_j rotz(theta_j) rotx(alpha_j) and o_{j+1} = o_j + d_j z_j + a_j x_{j+1}.
    Complex inputs give complex outputs (the complex-step derivative, advisor/sensitivity.py).
    """
    n = q.shape[-1]
    dtype = np.result_type(q, bz, pitch, base)
    theta = np.empty((4, 4, n), dtype=dtype)
    np.add(q, params.theta_offset[:, None], out=theta)
    theta[:, 3] = (-q[:, 0] - q[:, 2]) + _LEG_SIGN * (bz - pitch)    # Kinematic.m's theta4
    local = _dh_rotations(params, theta)                              # (3, 3, 4, 4, N)
    a, d = _dh_constants(params)[3:]
    R = np.empty((3, 3, 4, 5, n), dtype=dtype)
    np.multiply(base[:, :, None], _BASE_COLUMN_SIGN, out=R[:, :, :, 0])
    for j in range(4):
        vec3.matmul(R[:, :, :, j], local[:, :, :, j], out=R[:, :, :, j + 1])
    # o_{j+1} = o_j + a_j x_{j+1} + d_j z_j from o_0 = 0, summed in that order
    o = np.empty((3, 4, 5, n), dtype=dtype)
    o[:, :, 0] = 0.0
    o[:, :, 1:] = R[:, 0, :, 1:] * a + R[:, 2, :, :4] * d
    vec3.accumulate(o, axis=2)
    com = o + vec3.matvec(R, _rc(params)) if centres else None
    return R, o, com, theta


#: THESIS_LEG_SIGN as a column (4, 1).
_LEG_SIGN = THESIS_LEG_SIGN[:, None]


def rover_centre_of_mass(params: RoverParams, frames: LegFrames) -> np.ndarray:
    """Centre of mass of the whole rover in U (N, 3), metres.

    Shared links (platform, differential and conjunctional links of each side) count once:
    they are taken from the front legs (thesis RF for the R side, LF for the L side).
    """
    return vec3.aos(centre_of_mass_soa(params, vec3.soa(frames.com)))


def centre_of_mass_soa(params: RoverParams, com: np.ndarray) -> np.ndarray:
    """`rover_centre_of_mass` from the links' centres of mass (3, 4, 5, N) -> (3, N)."""
    m = params.masses
    total = m[0] * com[:, 0, 0]
    for front in (0, 2):
        total = total + m[1] * com[:, front, 1] + m[2] * com[:, front, 2]
    wheel_legs = m[3] * com[:, :, 3] + m[4] * com[:, :, 4]
    total = total + (wheel_legs[:, 0] + wheel_legs[:, 1] + wheel_legs[:, 2] + wheel_legs[:, 3])
    return total / params.total_mass
