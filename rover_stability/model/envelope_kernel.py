"""The acceleration envelope's closed form in the physical convention, compiled (numba).

criteria/acceleration_envelope.py states the physics and holds the numpy formulation
(`_conditions`, `_interval`), which serves the numpy backend and is this kernel's test oracle
(test_acceleration_envelope: the same bounds and edges). Per cycle, from the model's outputs:

1. the affine conditions of admissibility along ax and ay, each > 0 where admissible: the six
   edge margins per weight minus the level (their slopes: the kernel's own `_edge_margins` of the
   load's derivative), the six wheel-pair and four single-wheel conditions of a non-negative
   solution of the support plane's balance (`_balance`, its minimum-norm solution and null
   vector, as `_solve_general` computes them); an impossible cycle (fewer than three carrying
   wheels, a degenerate balance, a non-finite value) gets the one condition -1;
2. the interval of offsets they leave on each axis, the conditions that bound it, the minimum
   edge and its slopes.

Everything is in the thesis's axes inside (`_balance` needs them; the edge margins and the
feasibility do not depend on the frame) and in the physical wheel order (support.PAIRS).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from rover_stability.model.frames import REP_AXES_TO_THESIS
from rover_stability.model.kernel import _JIT, _balance, _cross, _dot, _edge_margins, _gram_adjugate, _null_component
from rover_stability.model.support import PAIRS

#: Conditions per cycle: 6 edges (support.PAIRS), 6 wheel pairs (np.triu_indices(4, 1)), 4 wheels.
N_EDGES = 6
N_CONDITIONS = 16
_PAIRS = np.ascontiguousarray(PAIRS, np.int64)
_PAIR_I = np.ascontiguousarray(np.triu_indices(4, 1)[0], np.int64)
_PAIR_J = np.ascontiguousarray(np.triu_indices(4, 1)[1], np.int64)
_AXES = np.ascontiguousarray(REP_AXES_TO_THESIS, np.int64)


@nb.njit(**_JIT)
def envelope_rows(p: np.ndarray, nrm: np.ndarray, F: np.ndarray, M: np.ndarray, com: np.ndarray,
                  edge_mpw: np.ndarray, support: np.ndarray, attitude: np.ndarray, linear_acceleration: np.ndarray,
                  a_forward: np.ndarray, has_linear_acceleration: bool, weight: float, scale: float, level: float,
                  limit: float, null_tolerance: float, values: np.ndarray, edges: np.ndarray) -> None:
    """The envelopes of n cycles.

    In: p, nrm (n, 4, 3) contact points and surface normals (REP 103, physical wheel order);
    F, M, com (n, 3) applied force (N), applied moment about the platform centre (N*m), centre of
    mass (m); edge_mpw (n, 6) edge margins per weight (m, NaN where not an edge); support (n, 4)
    bool; attitude (n, 3) the model's output attitude; linear_acceleration (n, 3) as given to the
    model (m/s^2) when has_linear_acceleration, else a_forward (n,) the thesis's a4 theta4''
    (criteria.acceleration_envelope.measured_acceleration, whose numpy this mirrors); weight (N);
    scale = inertial sign x total mass (kg); level (m); limit (m/s^2); null_tolerance (|v_w|
    below it is zero).
    Out: values (n, 9) ax_min, ax_max, ay_min, ay_max (m/s^2, +-inf beyond the limit, NaN none),
    the measured acceleration (3), dmargin_dax, dmargin_day (the minimum edge's slopes, m per
    m/s^2, NaN without an edge); edges (n, 5) int64 ax_min_edge, ax_max_edge, ay_min_edge,
    ay_max_edge, min_edge (support.PAIRS index, -1 none). A cycle whose measured acceleration is
    not finite gets NaN values and -1 edges."""
    n = p.shape[0]
    pt, nt, Mc = np.empty((4, 3)), np.empty((4, 3)), np.empty((4, 3))
    nu, x, y, w3 = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    loads = np.empty((3, 2, 3))                    # [load a0 / d/dax / d/day, force / moment, axis]
    A, b, s = np.empty((3, 4)), np.empty((3, 3)), np.empty((32, 8))
    AAt, adj, N0 = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 4))
    v, c0, c1, c2 = np.empty(4), np.empty(3), np.empty(3), np.empty(3)
    rows = np.empty((N_EDGES, 2))
    value, slope = np.empty(N_CONDITIONS), np.empty((2, N_CONDITIONS))
    allowed = np.empty(4, np.bool_)
    a0 = np.empty(3)
    lo, hi = np.empty(2), np.empty(2)
    for i in range(n):
        # the measured acceleration in the model's heading frame
        roll, pitch = attitude[i, 0], attitude[i, 1]
        if has_linear_acceleration:
            yaw = attitude[i, 2]
            psi = math.atan2(-math.cos(pitch) * math.sin(yaw), math.cos(roll) * math.cos(yaw)
                             + math.sin(roll) * math.sin(pitch) * math.sin(yaw))
            cs, sn = math.cos(psi), math.sin(psi)
            la = linear_acceleration[i]
            a0[0], a0[1], a0[2] = cs * la[0] - sn * la[1], sn * la[0] + cs * la[1], la[2]
        else:
            a0[0] = a_forward[i] * math.cos(pitch)
            a0[1] = a_forward[i] * (math.sin(roll) * math.sin(pitch))
            a0[2] = a_forward[i] * (-math.cos(roll) * math.sin(pitch))
        if not (math.isfinite(a0[0]) and math.isfinite(a0[1]) and math.isfinite(a0[2])):
            for c in range(9):
                values[i, c] = math.nan
            for c in range(5):
                edges[i, c] = -1
            continue
        # thesis axes
        for w in range(4):
            allowed[w] = support[i, w]
            for c in range(3):
                pt[w, c] = p[i, w, _AXES[c]]
                nt[w, c] = nrm[i, w, _AXES[c]]
        for c in range(3):
            loads[0, 0, c] = F[i, _AXES[c]]
            loads[0, 1, c] = M[i, _AXES[c]]
            nu[c] = ((nt[0, c] + nt[1, c]) + nt[2, c]) + nt[3, c]
        norm = math.sqrt(_dot(nu, nu))
        for c in range(3):
            nu[c] = nu[c] / norm
        # the load's derivatives: s_i m e_k and s_i m com x e_k (REP 103 axes, then thesis)
        for k in range(2):
            for c in range(3):
                x[c] = scale if c == k else 0.0
                y[c] = com[i, c]
            _cross(y, x, w3)
            for c in range(3):
                loads[1 + k, 0, c] = x[_AXES[c]]
                loads[1 + k, 1, c] = w3[_AXES[c]]
        for c in range(N_CONDITIONS):
            value[c] = 1.0
            slope[0, c] = 0.0
            slope[1, c] = 0.0
        possible = True
        # 1. the edges
        for k in range(2):
            for w in range(4):
                for c in range(3):
                    x[c] = pt[w, c]
                    y[c] = loads[1 + k, 0, c]
                _cross(x, y, w3)
                for c in range(3):
                    Mc[w, c] = loads[1 + k, 1, c] - w3[c]
            _edge_margins(pt, nu, Mc, allowed, _PAIRS, rows, 0, k, x, y)
        for e in range(N_EDGES):
            g = edge_mpw[i, e]
            if g == g:
                value[e] = g - level
                slope[0, e] = rows[e, 0] / weight
                slope[1, e] = rows[e, 1] / weight
        # 2. the balance's feasibility
        count = 0
        for w in range(4):
            count += 1 if allowed[w] else 0
        for load in range(3):
            length = _balance(pt, nt, loads[load, 0], loads[load, 1], nu, A, b[load], s)
            if length != length:
                possible = False
        if possible and count >= 3:
            det = _gram_adjugate(A, AAt, adj)
            if abs(det) < 1e-18:
                possible = False
            else:
                for load in range(3):
                    for r in range(3):
                        x[r] = ((adj[r, 0] * b[load, 0] + adj[r, 1] * b[load, 1]) + adj[r, 2] * b[load, 2]) / det
                    for w in range(4):
                        N0[load, w] = (A[0, w] * x[0] + A[1, w] * x[1]) + A[2, w] * x[2]
                vn = 0.0
                for w in range(4):
                    v[w] = _null_component(A, w, c0, c1, c2, x)
                    vn += v[w] * v[w]
                vn = math.sqrt(vn)
                for w in range(4):
                    v[w] = v[w] / vn
                if count == 4:
                    for q in range(6):
                        a, bb = _PAIR_I[q], _PAIR_J[q]
                        if abs(v[a]) > null_tolerance and abs(v[bb]) > null_tolerance and v[a] * v[bb] < 0.0:
                            value[N_EDGES + q] = N0[0, a] * abs(v[bb]) + N0[0, bb] * abs(v[a])
                            for k in range(2):
                                slope[k, N_EDGES + q] = N0[1 + k, a] * abs(v[bb]) + N0[1 + k, bb] * abs(v[a])
                    for w in range(4):
                        if abs(v[w]) <= null_tolerance:
                            value[12 + w] = N0[0, w]
                            for k in range(2):
                                slope[k, 12 + w] = N0[1 + k, w]
                else:
                    off = 0
                    while allowed[off]:
                        off += 1
                    if abs(v[off]) <= null_tolerance:
                        possible = False
                    else:
                        for w in range(4):
                            if allowed[w]:
                                ratio = v[w] / v[off]
                                value[12 + w] = N0[0, w] - N0[0, off] * ratio
                                for k in range(2):
                                    slope[k, 12 + w] = N0[1 + k, w] - N0[1 + k, off] * ratio
        if count < 3:
            possible = False
        for c in range(N_CONDITIONS):
            if not (math.isfinite(value[c]) and math.isfinite(slope[0, c]) and math.isfinite(slope[1, c])):
                possible = False
        if not possible:
            for c in range(N_CONDITIONS):
                value[c] = 1.0
                slope[0, c] = 0.0
                slope[1, c] = 0.0
            value[0] = -1.0
        # the minimum edge and its slopes
        best, best_value = -1, math.inf
        for e in range(N_EDGES):
            g = edge_mpw[i, e]
            if g == g and (best < 0 or g - level < best_value):
                best, best_value = e, g - level
        edges[i, 4] = best
        for k in range(3):
            values[i, 4 + k] = a0[k]
        for k in range(2):
            values[i, 7 + k] = slope[k, best] if best >= 0 else math.nan
        # 3. the interval per axis
        for k in range(2):
            lower, upper, at_lo, at_hi, dead = -math.inf, math.inf, 0, 0, False
            for c in range(N_CONDITIONS):
                kk, vv = slope[k, c], value[c]
                if kk > 0.0:
                    r = -vv / kk
                    if r > lower:
                        lower, at_lo = r, c
                elif kk < 0.0:
                    r = -vv / kk
                    if r < upper:
                        upper, at_hi = r, c
                elif vv <= 0.0:
                    dead = True
            if dead or not (lower < upper) or lower >= limit or upper <= -limit:
                lo[k], hi[k] = math.nan, math.nan
            else:
                lo[k] = -math.inf if lower <= -limit else lower
                hi[k] = math.inf if upper >= limit else upper
            values[i, 2 * k] = a0[k] + lo[k]
            values[i, 2 * k + 1] = a0[k] + hi[k]
            for side in range(2):
                bound = lo[k] if side == 0 else hi[k]
                at = at_lo if side == 0 else at_hi
                name = -1
                if math.isfinite(bound):
                    if at < N_EDGES:
                        name = at
                    else:
                        smallest = math.inf
                        for e in range(N_EDGES):
                            if edge_mpw[i, e] == edge_mpw[i, e]:
                                ge = value[e] + slope[k, e] * bound
                                if name < 0 or ge < smallest:
                                    name, smallest = e, ge
                edges[i, 2 * k + side] = name
