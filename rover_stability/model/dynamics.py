"""Floating-base recursive Newton-Euler for the four legs (thesis ch. 3, App. D, Rne_base9.m).

Vectorised over samples and legs, in the universal frame U (thesis axes: x_U up). This is the
fast path; `dynamics_reference.py` is the plain link-by-link recursion in DH frames that it is
tested against.

Dynamics convention (the one place it enters the physics): every link carries the applied load
    f = m g + k m a_c,        tau = k (I w' + w x I w)
with g = (-g, 0, 0) and a_c the link's centre-of-mass acceleration (kinematic, without gravity):
k = -1 is d'Alembert (`physical`: the inertial load opposes the acceleration, so a forward
acceleration loads the rear wheels); k = +1 is the listing's choice (`thesis`: base acceleration
[-g, 0, 0] + a, so its published curves describe a rover braking at the stated rate).
The ground pushes each wheel with N n at the contact point. Balance of the whole rover is
  sum(f) + sum(N n) = universal force,  sum(c x f + tau) + sum(p x N n) = universal moment.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from rover_stability.model import vec3
from rover_stability.model.frames import THESIS_LEG_FRONT, THESIS_LEG_SIDE
from rover_stability.model.kinematics import LegFrames
from rover_stability.model.rover_parameters import RoverParams


class Convention(enum.StrEnum):
    """The dynamics convention: `physical` (d'Alembert inertial terms, the product's default) or
    `thesis` (the listing's opposite sign, kept to reproduce the printed numbers)."""

    PHYSICAL = "physical"
    THESIS = "thesis"


#: Inertial sign k per convention (see the module docstring).
INERTIAL_SIGN: dict[str, float] = {Convention.PHYSICAL: -1.0, Convention.THESIS: 1.0}

#: Which (leg, link) entries are distinct bodies: the platform once (leg 0), the differential
#: and conjunctional links once per side (front legs 0 and 2), shoulders and wheels per leg.
BODY_MASK: np.ndarray = np.array([
    [1, 1, 1, 1, 1],
    [0, 0, 0, 1, 1],
    [0, 1, 1, 1, 1],
    [0, 0, 0, 1, 1],
], dtype=float)
#: The distinct bodies as flat (leg * 5 + link) indices, in (leg, link) order.
_BODIES: np.ndarray = np.flatnonzero(BODY_MASK)
#: Parent frame of each link: link j turns about z_{j-1} through o_{j-1} (the platform, link 0,
#: hangs at o_0).
_PARENT: np.ndarray = np.array([0, 0, 1, 2, 3])
#: Links of the nine lever arms of `_forward_recursion`: the five centres of mass, then the four
#: joint-to-joint arms o_j - o_{j-1} (j = 1..4).
_ARM_LINK: np.ndarray = np.array([0, 1, 2, 3, 4, 1, 2, 3, 4])
#: Front and rear legs per side (thesis legs 0, 1 are the R side; 2, 3 the L side), and each leg's side.
_FRONT, _REAR = np.flatnonzero(THESIS_LEG_FRONT), np.flatnonzero(~THESIS_LEG_FRONT)
_SIDE = THESIS_LEG_SIDE


def inertial_sign(convention: str) -> float:
    try:
        return INERTIAL_SIGN[convention]
    except KeyError:
        raise ValueError(f"unknown dynamics convention {convention!r}; use one of "
                         f"{[str(c) for c in Convention]}") from None


@dataclass(frozen=True)
class LinkMotion:
    """Angular velocity/acceleration and centre-of-mass acceleration of every leg link in U.

    omega, omega_dot, a_com: (N, 4, 5, 3) (rad/s, rad/s^2, m/s^2); link 0 is the platform.
    """

    omega: np.ndarray
    omega_dot: np.ndarray
    a_com: np.ndarray


@dataclass(frozen=True)
class LinkLoads:
    """Applied loads (gravity + inertial, per the convention) on every leg link, in U.

    force, torque: (N, 4, 5, 3) (N, N*m); shared links repeat per leg (weight them with BODY_MASK).
    total_force, total_moment: (N, 3) sums over the distinct bodies; the moment is about the
    platform centre (the origin of U).
    moment_gravity, moment_inertial, moment_torque: (N, 3) parts of total_moment: moments of the
    weights, moments of the inertial forces k m a_c, and the sum of the inertial torques.
    """

    force: np.ndarray
    torque: np.ndarray
    total_force: np.ndarray
    total_moment: np.ndarray
    moment_gravity: np.ndarray
    moment_inertial: np.ndarray
    moment_torque: np.ndarray


def forward_recursion(frames: LegFrames, qd_legs: np.ndarray, qdd_legs: np.ndarray,
                      omega0: np.ndarray, omega0_dot: np.ndarray, a0: np.ndarray) -> LinkMotion:
    """Velocities and accelerations link by link (thesis eqs 3.15-3.38 with R_{i}^{i+1} = R^T),
    written in U: joint j turns link j about z_{j-1} through o_{j-1},
      w_j = w_{j-1} + z qd_j,   w'_j = w'_{j-1} + z qdd_j + w_{j-1} x z qd_j,
      a(o_{j}) = a(o_{j-1}) + w'_j x (o_j - o_{j-1}) + w_j x (w_j x (o_j - o_{j-1})),
    and the centre of mass likewise from o_{j-1}.

    qd_legs, qdd_legs: (N, 4, 4) joint rates (the wheel entry is the wheel's spin rate).
    omega0, omega0_dot: (N, 3) platform angular velocity/acceleration in U.
    a0: (N, 3) acceleration of the platform centre in U, without gravity (m/s^2).
    """
    ww, ac = _forward_recursion(vec3.soa_mat(frames.R), vec3.soa(frames.o), vec3.soa(frames.com),
                                np.asarray(qd_legs, float).transpose(1, 2, 0),
                                np.asarray(qdd_legs, float).transpose(1, 2, 0),
                                vec3.soa(np.asarray(omega0, float)), vec3.soa(np.asarray(omega0_dot, float)),
                                vec3.soa(np.asarray(a0, float)))
    return LinkMotion(omega=vec3.aos(ww[:, 0]), omega_dot=vec3.aos(ww[:, 1]), a_com=vec3.aos(ac))


def _forward_recursion(R: np.ndarray, o: np.ndarray, com: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                       w0: np.ndarray, wd0: np.ndarray, a0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`forward_recursion` on component-first, sample-last arrays: R (3, 3, 4, 5, N), o and com
    (3, 4, 5, N), qd and qdd (4, 4, N), w0, wd0, a0 (3, N). Returns [w, w'] (3, 2, 4, 5, N) and
    the centres of mass' accelerations (3, 4, 5, N)."""
    n = R.shape[-1]
    dtype = np.result_type(R, o, com, qd, qdd, w0, wd0, a0)      # complex in the complex step
    z = R[:, 2, :, :4]                                   # z_{j-1} of joints j = 1..4: (3, 4, 4, N)
    ww = np.empty((3, 2, 4, 5, n), dtype=dtype)
    w, wd = ww[:, 0], ww[:, 1]
    # w_j = w_{j-1} + z_{j-1} qd_j
    w[:, :, 0] = w0[:, None]
    np.multiply(z, qd, out=w[:, :, 1:])
    vec3.accumulate(w, axis=2)
    # w'_j = (w'_{j-1} + z_{j-1} qdd_j) + (w_{j-1} x z_{j-1}) qd_j: a running sum over the terms
    # interleaved in that order
    terms = np.empty((3, 4, 9, n), dtype=dtype)
    terms[:, :, 0] = wd0[:, None]
    np.multiply(z, qdd, out=terms[:, :, 1::2])
    np.multiply(vec3.cross(w[:, :, :4], z), qd, out=terms[:, :, 2::2])
    vec3.accumulate(terms, axis=2)
    wd[...] = terms[:, :, ::2]
    # lever arms: centres of mass from their joints (c_j - o_{j-1}), then joint to joint (o_j - o_{j-1})
    arm = np.empty((3, 4, 9, n), dtype=dtype)
    np.subtract(com, o.take(_PARENT, axis=2), out=arm[:, :, :5])
    np.subtract(o[:, :, 1:], o[:, :, :4], out=arm[:, :, 5:])
    ww9 = ww.take(_ARM_LINK, axis=3)                     # [w, w'] of each arm's link
    t = vec3.cross(ww9, arm[:, None])                    # [w x r, w' x r]
    acc = vec3.cross(ww9[:, 0], t[:, 0])                 # w x (w x r)
    acc += t[:, 1]                                       # + w' x r
    # a(o_j) = a(o_{j-1}) + (w'_j x r + w_j x (w_j x r)) over the joint-to-joint arms
    a_o = np.empty((3, 4, 5, n), dtype=dtype)
    a_o[:, :, 0] = a0[:, None]
    a_o[:, :, 1:] = acc[:, :, 5:]
    vec3.accumulate(a_o, axis=2)
    ac = a_o.take(_PARENT, axis=2)
    ac += acc[:, :, :5]
    return ww, ac


@vec3.per_params
def _load_constants(params: RoverParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Link weights m g (3, 1, 5, 1) with g = (-g, 0, 0), masses (1, 5, 1), the inertia tensors
    in the links' frames, component-first (3, 3, 1, 1, 5, 1) (only the diagonals (3, 1, 1, 5, 1)
    when all are diagonal), and whether they are."""
    m = params.masses
    weight = np.zeros((3, 1, 5, 1))
    weight[0, 0, :, 0] = m * -params.gravity
    inertia = np.ascontiguousarray(params.inertia.transpose(1, 2, 0))[:, :, None, None, :, None]
    if np.all(params.inertia == params.inertia * np.eye(3)):
        inertia = inertia[[0, 1, 2], [0, 1, 2]]                 # (3, 1, 1, 5, 1): the diagonals
    return weight, m[None, :, None], inertia, inertia.ndim == 5


def _inertia_times(inertia: np.ndarray, diagonal: bool, y: np.ndarray) -> np.ndarray:
    """I y for the links' inertia tensors (3, 3, 1, 1, 5, 1), or their diagonals (3, 1, 1, 5, 1)
    when all are diagonal, and vectors y (3, 2, 4, 5, N) in the links' frames. (With diagonal
    tensors the product is componentwise: the off-diagonal terms are exact zeros.)"""
    if diagonal:
        return y * inertia
    return vec3.matvec(inertia, y)


def link_loads(params: RoverParams, frames: LegFrames, motion: LinkMotion, convention: str) -> LinkLoads:
    """Applied loads of every link (gravity and inertial terms, per the convention), in U."""
    ww = vec3.stack1([vec3.soa(motion.omega), vec3.soa(motion.omega_dot)])
    Y, S = _link_loads(params, vec3.soa_mat(frames.R), vec3.soa(frames.com), ww, vec3.soa(motion.a_com),
                       inertial_sign(convention))
    return _loads_from_soa(Y, S)


def _loads_from_soa(Y: np.ndarray, S: np.ndarray) -> LinkLoads:
    a = vec3.aos
    return LinkLoads(force=a(Y[:, 3]), torque=a(Y[:, 2]), total_force=a(S[:, 3]),
                     total_moment=a(S[:, 0] + S[:, 1] + S[:, 2]),
                     moment_gravity=a(S[:, 0]), moment_inertial=a(S[:, 1]), moment_torque=a(S[:, 2]))


def _link_loads(params: RoverParams, R: np.ndarray, com: np.ndarray, ww: np.ndarray, a_com: np.ndarray,
                k: float) -> tuple[np.ndarray, np.ndarray]:
    """`link_loads` on component-first, sample-last arrays: R (3, 3, 4, 5, N), com (3, 4, 5, N),
    [w, w'] (3, 2, 4, 5, N), a_com (3, 4, 5, N), inertial sign k.

    Returns Y (3, 4 kinds, 4, 5, N), per link: [c x m g, c x k m a_c, tau, f] with
    f = m g + k m a_c and tau = k (I w' + w x I w) (I in U: R I_link R^T), and S (3, 4, N), the
    sums of the four over the distinct bodies (BODY_MASK, in (leg, link) order).
    """
    n = R.shape[-1]
    weight, m, inertia, diagonal = _load_constants(params)
    Rb = R[:, :, None]                                           # (3, 3, 1, 4, 5, N)
    Iww = vec3.matvec(Rb, _inertia_times(inertia, diagonal, vec3.matTvec(Rb, ww)))   # [I w, I w'] in U
    dtype = np.result_type(R, com, ww, a_com)                    # complex in the complex step
    Y = np.empty((3, 4, 4, 5, n), dtype=dtype)
    fgi = np.empty((3, 2, 4, 5, n), dtype=dtype)                 # [m g, k m a_c]
    fgi[:, 0] = weight
    np.multiply(k * m, a_com, out=fgi[:, 1])
    vec3.cross(com[:, None], fgi, out=Y[:, :2])
    tau = vec3.cross(ww[:, 0], Iww[:, 0])
    tau += Iww[:, 1]
    np.multiply(k, tau, out=Y[:, 2])
    np.add(fgi[:, 0], fgi[:, 1], out=Y[:, 3])
    S = vec3.sum_axis(Y.reshape(3, 4, 20, n).take(_BODIES, axis=2), axis=2)
    return Y, S


def contact_forces(normal_force: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Ground forces on the wheels in U (N, 4, 3) from magnitudes (N, 4) and unit normals (N, 4, 3)."""
    return normal_force[..., None] * normals


@dataclass(frozen=True)
class UniversalWrench:
    """Universal force and moment at the platform (about its centre, U axes) and the moment's parts.

    force, moment, moment_gravity, moment_inertial, moment_torque, moment_normal: (N, 3).
    moment = moment_gravity + moment_inertial + moment_torque + moment_normal.
    """

    force: np.ndarray
    moment: np.ndarray
    moment_gravity: np.ndarray
    moment_inertial: np.ndarray
    moment_torque: np.ndarray
    moment_normal: np.ndarray


def universal_wrench(loads: LinkLoads, contact_points: np.ndarray, f_contact: np.ndarray) -> UniversalWrench:
    """Universal force and moment (eqs 3.63, 3.70, App. F) given the ground forces (N, 4, 3)."""
    fc = vec3.soa(np.asarray(f_contact, float))
    pxf = vec3.cross(vec3.soa(np.asarray(contact_points, float)), fc)
    force, m_normal = _universal_wrench(vec3.soa(loads.total_force), vec3.soa(loads.total_moment), fc, pxf)
    return UniversalWrench(
        force=vec3.aos(force), moment=vec3.aos(vec3.soa(loads.total_moment) + m_normal),
        moment_gravity=loads.moment_gravity, moment_inertial=loads.moment_inertial,
        moment_torque=loads.moment_torque, moment_normal=vec3.aos(m_normal),
    )


def _universal_wrench(total_force: np.ndarray, total_moment: np.ndarray, fc: np.ndarray,
                      pxf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Universal force (3, N) and the ground forces' moment (3, N) from the applied totals (3, N),
    the ground forces fc (3, 4, N) and their moments about the origin pxf = p x fc (3, 4, N)."""
    return total_force + _sum4(fc), _sum4(pxf)


def _sum4(x: np.ndarray) -> np.ndarray:
    """Sum over the four wheels (axis 1) in wheel order: (3, 4, N) -> (3, N)."""
    return x[:, 0] + x[:, 1] + x[:, 2] + x[:, 3]


def joint_torques(frames: LegFrames, loads: LinkLoads, f_contact: np.ndarray) -> np.ndarray:
    """Generalised joint torques Q (N, 4, 4) per thesis leg [differential, conjunctional,
    shoulder, wheel] (N*m), the torque each joint's actuator exerts on its outer link.

    Q_j = -z_{j-1} . W_j with W_j the moment about joint j (at o_{j-1}) of all applied and ground
    loads outboard of it (eqs 3.64-3.76 with T the moment exerted by link j on link j-1 and the
    transposed rotation, see docs/departures.md). The differential and conjunctional joints carry
    both legs of their side; their entries repeat in the front and rear legs of that side.
    """
    fc = vec3.soa(np.asarray(f_contact, float))
    o = vec3.soa(frames.o)
    pxf = vec3.cross(o[:, :, 4], fc)
    Q = _joint_torques(vec3.soa_mat(frames.R), o, vec3.soa(frames.com), vec3.soa(loads.force),
                       vec3.soa(loads.torque), fc, pxf)
    return Q.transpose(2, 0, 1)


def _joint_torques(R: np.ndarray, o: np.ndarray, com: np.ndarray, f: np.ndarray, tau: np.ndarray,
                   fc: np.ndarray, pxf: np.ndarray) -> np.ndarray:
    """`joint_torques` on component-first, sample-last arrays: R (3, 3, 4, 5, N), o, com, f, tau
    (3, 4, 5, N), ground forces fc and their moments p x fc (3, 4, N). Returns Q (4, 4, N).

    Loads are carried as [force, moment about the U origin] pairs (2, 3, ...)."""
    n = R.shape[-1]
    link = np.empty((2, 3, 4, 5, n))
    link[0] = f
    vec3.cross(com, f, out=link[1])
    link[1] += tau
    ground = np.array([fc, pxf])                                  # (2, 3, 4, N)
    # subtrees per leg: wheel (+ ground), shoulder (+ wheel); per side: conjunctional and
    # differential links (taken once, from the front leg) carrying both legs of the side
    sub = np.empty((2, 3, 4, 4, n))                               # [..., leg, joint, N]
    w4 = np.add(link[..., 4, :], ground, out=sub[..., 3, :])
    w3 = np.add(w4, link[..., 3, :], out=sub[..., 2, :])
    w2 = w3.take(_FRONT, axis=2) + w3.take(_REAR, axis=2) + link[..., 2, :].take(_FRONT, axis=2)
    w1 = w2 + link[..., 1, :].take(_FRONT, axis=2)
    sub[..., 1, :] = w2.take(_SIDE, axis=2)
    sub[..., 0, :] = w1.take(_SIDE, axis=2)
    # moment about joint j (at o_{j-1}): W = M - o_{j-1} x F;  Q_j = -z_{j-1} . W
    W = sub[1] - vec3.cross(o[:, :, :4], sub[0])
    return -vec3.dot(R[:, 2, :, :4], W)
