"""The support polygon and the exact moment of the applied load about each of its edges.

Pure model physics (no ROS). Wheel order RF, RR, LF, LR (physical labels, frames.WHEELS).

Support polygon
---------------
The wheels that may carry load (`may_carry`, (N, 4) bool: not hinted NO_CONTACT, and on the
ground by the geometry rule that feeds the same mask) span the polygon: the convex hull of their
contact points seen along the support normal nu (the normalised sum of the wheels' surface
normals, contact._Geo.nu). Its edges are wheel pairs, always named with the wheels in
frames.WHEELS order and listed in the order of PAIRS: the rectangle's sides in frames.EDGES
order, then the diagonals:

    rf-lf (front), rr-lr (rear), lf-lr (left), rf-rr (right), rf-lr, rr-lf.

A pair (a, b) of carrying wheels is an edge when every other carrying wheel lies on one side of
the line through p_a and p_b (seen along nu, within SIDE_TOLERANCE m^2 of signed area). So four
wheels in convex position give the quadrilateral (its four sides, no diagonal); four wheels with
one inside the triangle of the others (a non-convex footprint) give that triangle; three wheels
give the triangle, one of whose sides is a diagonal; two wheels give the line between them (it
has two sides: the edge's margin is the smaller of the two, minus the absolute moment); one or
no wheel gives no edge.

Edge margin
-----------
The margin of an edge (a, b) is the moment of the applied load (F, M_o: the links' weights and
d'Alembert loads about the platform centre, everything but the ground: ModelOutput.applied_force,
applied_moment) about the line through the two contacts,

    m_ab = (M_o - p_a x F) . e,

e the unit edge direction oriented so that the other carrying wheels lie on its right seen along
nu (((p_w - p_a) x e) . nu > 0): then m_ab > 0 presses the other wheels onto the ground
(restoring) and m_ab < 0 lifts them (the rover tips about the edge). In N*m; per weight in m.

Why it is exact for any support: in equilibrium of the whole rover, M_o + sum_w p_w x f_w = 0
about the origin for the ground forces f_w (whatever their direction: normal, traction,
friction). Taken about the line through p_a and p_b: (p_w - p_a) x f_w . e vanishes for w = a
(zero arm) and for w = b (p_b - p_a is parallel to e, so the triple product is zero). Hence
m_ab = - sum over the OTHER wheels of ((p_w - p_a) x f_w) . e: it does not depend on the two
edge wheels' forces, nor on how the load is shared (the minimum-norm distribution or any
other), and it is positive exactly when the other wheels must push to hold the rover.
"""
from __future__ import annotations

import numpy as np

from rover_stability.model import vec3
from rover_stability.model.frames import WHEELS

#: The six wheel pairs (physical wheel indices, a < b) in the documented edge order: front,
#: rear, left, right (frames.EDGES), then the diagonals rf-lr and rr-lf.
PAIRS: np.ndarray = np.array([[0, 2], [1, 3], [2, 3], [0, 1], [0, 3], [1, 2]])
#: Their names ("rf-rr", ...).
PAIR_NAMES: tuple[str, ...] = tuple(f"{WHEELS[a]}-{WHEELS[b]}" for a, b in PAIRS)
#: The pair of each named edge of the thesis's rectangle, frames.EDGES order (front, rear, left,
#: right): front = rf-lf, rear = rr-lr, left = lf-lr, right = rf-rr (the first four pairs).
RECTANGLE_PAIRS: np.ndarray = np.array([0, 1, 2, 3])
#: margin_min_edge value when the support has no edge (fewer than two wheels).
NO_EDGE = 255
#: Signed area (m^2) within which a wheel counts as on an edge's line (for the side test).
SIDE_TOLERANCE = 1e-12


def pair_name(index: int) -> str:
    """The name of PAIRS[index] ("" for NO_EDGE)."""
    return "" if index == NO_EDGE else PAIR_NAMES[index]


def support_name(may_carry: np.ndarray) -> str:
    """The wheels of one support mask (4,) joined by '+', e.g. "rf+rr+lf" ("" for none)."""
    return "+".join(w for w, m in zip(WHEELS, np.asarray(may_carry, bool).tolist()) if m)


def edge_margins(contact_points: np.ndarray, surface_normals: np.ndarray, applied_force: np.ndarray,
                 applied_moment: np.ndarray, may_carry: np.ndarray) -> np.ndarray:
    """Edge margins (N, 6) in N*m, PAIRS order, NaN where the pair is not an edge of the support
    polygon. contact_points, surface_normals (N, 4, 3) (any right-handed frame, e.g. REP 103),
    applied_force (N, 3), applied_moment (N, 3) about the frame's origin, may_carry (N, 4) bool."""
    p = vec3.soa(np.asarray(contact_points, float))
    n = vec3.soa(np.asarray(surface_normals, float))
    nu = np.add.reduce(n, axis=1)
    nu = nu / np.sqrt(vec3.dot(nu, nu))
    return _edge_margins(p, nu, vec3.soa(np.asarray(applied_force, float)),
                         vec3.soa(np.asarray(applied_moment, float)), np.asarray(may_carry, bool).T, PAIRS).T


def hull_wheels(contact_points: np.ndarray, surface_normals: np.ndarray, may_carry: np.ndarray) -> np.ndarray:
    """(N, 4) bool: the carrying wheels that are vertices of the support polygon (a wheel inside
    the hull of the others is not); with two carrying wheels both, with fewer none."""
    p = vec3.soa(np.asarray(contact_points, float))
    n = vec3.soa(np.asarray(surface_normals, float))
    nu = np.add.reduce(n, axis=1)
    nu = nu / np.sqrt(vec3.dot(nu, nu))
    is_edge, _ = _hull_edges(p, nu, np.asarray(may_carry, bool).T, PAIRS)
    out = np.zeros(is_edge.shape[1:] + (4,), bool)
    for k, (a, b) in enumerate(PAIRS):
        out[:, a] |= is_edge[k]
        out[:, b] |= is_edge[k]
    return out


def _hull_edges(p: np.ndarray, nu: np.ndarray, allowed: np.ndarray, pairs: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Which pairs are edges of the support polygon, and their orientation.

    p (3, 4, N) contact points, nu (3, N) unit support normal, allowed (4, N) bool, pairs (P, 2)
    wheel indices into p's wheel axis. Returns is_edge (P, N) bool and orientation (P, N):
    +1 when the other carrying wheels lie on the right of a -> b seen along nu, -1 on its left,
    0 when there is no other wheel off the line (a two-wheel support: both sides count)."""
    n_pairs, size = len(pairs), p.shape[-1]
    is_edge = np.zeros((n_pairs, size), bool)
    orient = np.zeros((n_pairs, size))
    for k, (a, b) in enumerate(np.asarray(pairs).tolist()):
        d = p[:, b] - p[:, a]
        right = np.zeros(size, bool)
        left = np.zeros(size, bool)
        for w in range(p.shape[1]):
            if w == a or w == b:
                continue
            s = vec3.dot(vec3.cross(p[:, w] - p[:, a], d), nu)         # > 0: w on the right of a -> b
            right |= allowed[w] & (s > SIDE_TOLERANCE)
            left |= allowed[w] & (s < -SIDE_TOLERANCE)
        is_edge[k] = allowed[a] & allowed[b] & ~(right & left)
        orient[k] = np.where(right, 1.0, np.where(left, -1.0, 0.0))
    return is_edge, orient


def _edge_margins(p: np.ndarray, nu: np.ndarray, F: np.ndarray, M: np.ndarray, allowed: np.ndarray,
                  pairs: np.ndarray) -> np.ndarray:
    """`edge_margins` on component-first, sample-last arrays: p (3, 4, N), nu, F, M (3, N),
    allowed (4, N), pairs (P, 2) -> (P, N) (NaN where not an edge). The kernel (kernel.py,
    `_edge_margins`) does the same operations in the same order."""
    is_edge, orient = _hull_edges(p.real, nu.real, allowed, pairs)       # complex p: the complex step
    out = np.full(is_edge.shape, np.nan, dtype=np.result_type(p, F, M))
    for k, (a, b) in enumerate(np.asarray(pairs).tolist()):
        d = p[:, b] - p[:, a]
        e = d / np.sqrt(vec3.dot(d, d))
        m = vec3.dot(M - vec3.cross(p[:, a], F), e)
        # -|m| as -m sign(m) (the same value; complex-step safe: advisor/sensitivity.py)
        val = np.where(orient[k] == 0.0, -m * np.sign(m.real), orient[k] * m)
        out[k] = np.where(is_edge[k], val, np.nan)
    return out
