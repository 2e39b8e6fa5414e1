"""The peer criteria of n cycles, compiled (numba): the one implementation behind
peer_criteria.criteria, edge_wheels and hull_wheels.

The formulas, the support polygon and the naming of the edges are peer_criteria's (its module
docstring). Each row (cycle) i is computed on its own, so n rows in one call give the bits of the
same rows one call at a time (the node calls with n = 1, evaluate with the whole recording):

1. the polygon: the supporting wheels that are vertices of the convex hull of their contacts
   seen along the support normal (the normalised sum of the wheels' surface normals), each wheel
   pair tested by the model kernel's own side test (model/kernel._edge_side, the one the model's
   edge margins use: the same polygon as ModelOutput.edge_margin's for the same support);
2. each named edge's axis (start, end) on that polygon (`_edge_wheels_row`: a start wheel off
   the polygon replaced by the previous vertex of the clockwise cycle, an end wheel by the next);
3. per edge the static, energy and dynamic margins and the Force-Angle measure and angle, in
   scalar float arithmetic (elementwise IEEE operations, sums left to right, numpy's cross
   product formula); a two-vertex polygon gives minus their absolute values, fewer than two NaN;
4. the minima over the edges (NaN propagates, as numpy's min).

The numpy formulation this replaced is the test oracle (criteria/reference/
peer_criteria_numpy.py; test/criteria/test_criteria_kernel.py: equal bits on the thesis
scenarios and on the suite's random in-limit states).

Arrays in and out are C-contiguous float64 / int64 / bool; peer_criteria makes them so.
numba's cache checks this file only: kernel_cache's ``--fresh`` (``make setup``) removes this
module's cached code with the model's.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from rover_stability.criteria.peer_criteria import _EPS, CLOCKWISE, EDGE_WHEELS
from rover_stability.model.kernel import _JIT, _JIT_NO_NRT, _dot, _edge_side, _fmax, _fmin
from rover_stability.model.support import PAIRS

#: Rows of `values` (and of `minima`): the criteria per edge, in this order.
FORCE_ANGLE, FORCE_ANGLE_ANGLE, STATIC_MARGIN, ENERGY_MARGIN, DYNAMIC_MARGIN = range(5)
N_VALUES = 5
#: Vertical surface normals (1, 4, 3) for an input that carries none.
VERTICAL_NORMALS: np.ndarray = np.array([[[0.0, 0.0, 1.0]] * 4])

_CYCLE = np.ascontiguousarray(CLOCKWISE, np.int64)             # the clockwise cycle of wheels
_POSITION = np.ascontiguousarray(np.argsort(CLOCKWISE), np.int64)   # each wheel's place in it
_EDGES = np.ascontiguousarray(EDGE_WHEELS, np.int64)          # (4, 2) named edges' wheels
_PAIRS = np.ascontiguousarray(PAIRS, np.int64)                # (6, 2) wheel pairs
_NAN = math.nan


@nb.njit(**_JIT_NO_NRT)
def _hull_row(p: np.ndarray, nrm: np.ndarray, support: np.ndarray, nu: np.ndarray, x: np.ndarray,
              y: np.ndarray, hull: np.ndarray) -> int:
    """support.hull_wheels of one row into hull (4,) bool: p, nrm (4, 3) contacts and surface
    normals, support (4,) bool; nu, x, y scratch 3-vectors. Returns the number of vertices."""
    for c in range(3):
        nu[c] = ((nrm[0, c] + nrm[1, c]) + nrm[2, c]) + nrm[3, c]
    norm = math.sqrt(_dot(nu, nu))
    for c in range(3):
        nu[c] = nu[c] / norm
    for w in range(4):
        hull[w] = False
    for k in range(_PAIRS.shape[0]):
        a, b = _PAIRS[k, 0], _PAIRS[k, 1]
        side = _edge_side(p, nu, support, a, b, x, y)
        if side == side:                                       # an edge
            hull[a] = True
            hull[b] = True
    count = 0
    for w in range(4):
        if hull[w]:
            count += 1
    return count


@nb.njit(**_JIT_NO_NRT)
def _edge_wheels_row(hull: np.ndarray, count: int, ew: np.ndarray) -> None:
    """peer_criteria.edge_wheels of one row into ew (4, 2): hull (4,) bool with `count` wheels."""
    for e in range(4):
        if count < 2:
            ew[e, 0] = -1
            ew[e, 1] = -1
            continue
        start, end = _POSITION[_EDGES[e, 0]], _POSITION[_EDGES[e, 1]]
        for k in range(4):                                     # the start, its predecessors, ...
            w = _CYCLE[(start + 4 - k) % 4]
            if hull[w]:
                ew[e, 0] = w
                break
        for k in range(4):                                     # the end, its successors, ...
            w = _CYCLE[(end + k) % 4]
            if hull[w]:
                ew[e, 1] = w
                break


@nb.njit(**_JIT_NO_NRT)
def _edge_values(p: np.ndarray, ia: int, ib: int, c: np.ndarray, F: np.ndarray, Mo: np.ndarray,
                 nc0: float, nc1: float, nc2: float, weight: float
                 ) -> tuple[float, float, float, float, float, float]:
    """(ssm, nesm, dsm, the Force-Angle's atan2 numerator and denominator, |f*|) of the edge
    p[ia] -> p[ib]; nc = Mo - c x F."""
    pa0, pa1, pa2 = p[ia, 0], p[ia, 1], p[ia, 2]
    pb0, pb1, pb2 = p[ib, 0], p[ib, 1], p[ib, 2]
    d0, d1, d2 = pb0 - pa0, pb1 - pa1, pb2 - pa2
    nd = math.sqrt((d0 * d0 + d1 * d1) + d2 * d2)
    a0, a1, a2 = d0 / nd, d1 / nd, d2 / nd
    # static stability margin: -(e_h x r_h)_z / |e_h|
    ca0, ca1, ca2 = c[0] - pa0, c[1] - pa1, c[2] - pa2
    ssm = -(d0 * ca1 - d1 * ca0) / math.sqrt(d0 * d0 + d1 * d1)
    # normalised energy stability margin: r the perpendicular from the edge line to c
    k = (ca0 * a0 + ca1 * a1) + ca2 * a2
    r0, r1, r2 = ca0 - k * a0, ca1 - k * a1, ca2 - k * a2
    cos_psi = math.sqrt(_fmin(_fmax(1.0 - a2 * a2, 0.0), 1.0))
    h = _fmax(math.sqrt((r0 * r0 + r1 * r1) + r2 * r2) * cos_psi - r2, 0.0)
    nesm = -h if ssm < 0 else h
    # dynamic stability margin: (M_o - p_a x F) . a / W
    m0 = Mo[0] - (pa1 * F[2] - pa2 * F[1])
    m1 = Mo[1] - (pa2 * F[0] - pa0 * F[2])
    m2 = Mo[2] - (pa0 * F[1] - pa1 * F[0])
    dsm = ((m0 * a0 + m1 * a1) + m2 * a2) / weight
    # Force-Angle: l the axis normal through c, f* = f_perp + (l^ x n) / |l|
    u0, u1, u2 = pb0 - c[0], pb1 - c[1], pb2 - c[2]
    k = (u0 * a0 + u1 * a1) + u2 * a2
    l0, l1, l2 = u0 - k * a0, u1 - k * a1, u2 - k * a2
    l_len = _fmax(math.sqrt((l0 * l0 + l1 * l1) + l2 * l2), _EPS)
    h0, h1, h2 = l0 / l_len, l1 / l_len, l2 / l_len
    k = (F[0] * a0 + F[1] * a1) + F[2] * a2
    fp0, fp1, fp2 = F[0] - k * a0, F[1] - k * a1, F[2] - k * a2
    k = (nc0 * a0 + nc1 * a1) + nc2 * a2
    s0, s1, s2 = a0 * k, a1 * k, a2 * k
    fs0 = fp0 + (h1 * s2 - h2 * s1) / l_len
    fs1 = fp1 + (h2 * s0 - h0 * s2) / l_len
    fs2 = fp2 + (h0 * s1 - h1 * s0) / l_len
    ty = ((fs1 * h2 - fs2 * h1) * a0 + (fs2 * h0 - fs0 * h2) * a1) + (fs0 * h1 - fs1 * h0) * a2
    tx = (fs0 * h0 + fs1 * h1) + fs2 * h2
    return ssm, nesm, dsm, ty, tx, math.sqrt((fs0 * fs0 + fs1 * fs1) + fs2 * fs2)


@nb.njit(**_JIT)
def criteria_rows(P: np.ndarray, nrm: np.ndarray, c: np.ndarray, F: np.ndarray, Mo: np.ndarray,
                  weight: float, support: np.ndarray, values: np.ndarray, minima: np.ndarray,
                  ew: np.ndarray) -> None:
    """The peer criteria of n rows.

    In: P (n, 4, 3) contact points (m); nrm (n, 4, 3) surface normals, or (1, 4, 3) for every
    row; c, F, Mo (n, 3) centre of mass (m), applied force (N), applied moment about the platform
    centre (N*m); weight (N, > 0); support (n, 4) bool, the wheels spanning the polygon.
    Out: values (5, n, 4) per edge FRONT, REAR, LEFT, RIGHT the Force-Angle measure (N), its
    angle (rad), the static, energy and dynamic margins (m) (rows FORCE_ANGLE ... DYNAMIC_MARGIN);
    minima (5, n) their minima over the edges; ew (n, 4, 2) int64 the (start, end) wheels of each
    edge's axis (-1 with fewer than two vertices, where values and minima are NaN)."""
    n = P.shape[0]
    shared_normals = nrm.shape[0] != n
    hull = np.empty(4, np.bool_)
    nu, x, y = np.empty(3), np.empty(3), np.empty(3)
    f_min = _EPS * max(weight, 1.0)
    for i in range(n):
        p = P[i]
        count = _hull_row(p, nrm[0] if shared_normals else nrm[i], support[i], nu, x, y, hull)
        _edge_wheels_row(hull, count, ew[i])
        if count < 2:
            for v in range(N_VALUES):
                minima[v, i] = _NAN
                for e in range(4):
                    values[v, i, e] = _NAN
            continue
        ci, Fi, Mi = c[i], F[i], Mo[i]
        f_len = math.sqrt((Fi[0] * Fi[0] + Fi[1] * Fi[1]) + Fi[2] * Fi[2])
        nc0 = Mi[0] - (ci[1] * Fi[2] - ci[2] * Fi[1])          # the net moment about c
        nc1 = Mi[1] - (ci[2] * Fi[0] - ci[0] * Fi[2])
        nc2 = Mi[2] - (ci[0] * Fi[1] - ci[1] * Fi[0])
        for e in range(4):
            ssm, nesm, dsm, ty, tx, fs_len = _edge_values(p, ew[i, e, 0], ew[i, e, 1], ci, Fi, Mi,
                                                          nc0, nc1, nc2, weight)
            theta = math.atan2(ty, tx) if fs_len > f_min else 0.0
            values[FORCE_ANGLE, i, e] = theta * f_len
            values[FORCE_ANGLE_ANGLE, i, e] = theta
            values[STATIC_MARGIN, i, e] = ssm
            values[ENERGY_MARGIN, i, e] = nesm
            values[DYNAMIC_MARGIN, i, e] = dsm
        for v in range(N_VALUES):
            if count == 2:                                     # a segment has no inside
                for e in range(4):
                    values[v, i, e] = -abs(values[v, i, e])
            m = values[v, i, 0]
            for e in range(1, 4):
                m = _fmin(m, values[v, i, e])
            minima[v, i] = m


@nb.njit(**_JIT)
def hull_rows(P: np.ndarray, nrm: np.ndarray, support: np.ndarray, hull: np.ndarray) -> None:
    """The polygon's vertices (n, 4) bool into hull, of P (n, 4, 3), nrm (n or 1, 4, 3) and
    support (n, 4) bool as criteria_rows takes them."""
    shared_normals = nrm.shape[0] != P.shape[0]
    nu, x, y = np.empty(3), np.empty(3), np.empty(3)
    for i in range(P.shape[0]):
        _hull_row(P[i], nrm[0] if shared_normals else nrm[i], support[i], nu, x, y, hull[i])


@nb.njit(**_JIT)
def edge_wheels_rows(hull: np.ndarray, ew: np.ndarray) -> None:
    """The edges' wheels (n, 4, 2) int64 into ew of the polygons' vertices hull (n, 4) bool."""
    for i in range(hull.shape[0]):
        count = 0
        for w in range(4):
            if hull[i, w]:
                count += 1
        _edge_wheels_row(hull[i], count, ew[i])


def warm() -> None:
    """Compile (or load from the cache) the three entry points for the types peer_criteria passes
    (kernel_cache calls it, so that no node or test compiles on its first cycle)."""
    P = np.array([[[0.3, -0.2, 0.0], [-0.3, -0.2, 0.0], [0.3, 0.2, 0.0], [-0.3, 0.2, 0.0]]])
    vec = np.array([[0.0, 0.0, 0.3]])
    support = np.ones((1, 4), np.bool_)
    criteria_rows(P, VERTICAL_NORMALS, vec, np.array([[0.0, 0.0, -9.81]]), vec * 0.0, 9.81, support,
                  np.empty((N_VALUES, 1, 4)), np.empty((N_VALUES, 1)), np.empty((1, 4, 2), np.int64))
    hull = np.empty((1, 4), np.bool_)
    hull_rows(P, VERTICAL_NORMALS, support, hull)
    edge_wheels_rows(hull, np.empty((1, 4, 2), np.int64))
