"""The model's per-sample computation compiled with numba: `RoverModel._evaluate` sample by sample.

`evaluate_rows` computes, for each sample, exactly what `RoverModel._evaluate` (model.py)
computes up to its output table `rows`: kinematics (kinematics.frames_soa), the floating-base
Newton-Euler recursion (dynamics._forward_recursion, _link_loads, _joint_torques), the contact
geometry and solvers (contact._check_geometry, _Geo, _pair_forces, _solve_general with _tipping,
_solve_thesis), the critical moments and margins (stability._critical_moments, _margins) and the
support polygon's edge margins (support._edge_margins, `_edge_margins` here), for BOTH dynamics
conventions. It works in the thesis's frames and leg order, on the model input's own
arrays (sample-first, REP 103 axes, physical wheel order, frames.JOINTS), so the reordering and
the heading removal of `_evaluate`'s prelude happen here too; only the kinematic attitude
(ModelInput.attitude None) is computed before, by its own compiled code
(rest_pose_kernel.kinematic_attitude_rows, the mirror of attitude.kinematic_attitude_soa). The
heading removal here is the compiled mirror of the model's (attitude.remove_heading_thesis,
rotate_about_vertical_thesis), tested bit for bit against it.

Interface: named structures (typing.NamedTuple, which numba passes like tuples), each built in
one place: KernelParams (the rover, the convention and the layouts; rover_model._kernel_params,
once per RoverModel), KernelInput (the input arrays; rover_model._kernel_input), KernelOutput
(`_outputs`) and the per-call / per-chunk scratch Workspace (`_workspace`).

Every sum is taken in the order the numpy path takes it (vec3.py: left to right; the thirteen
bodies of `_link_loads` in blocks of seven), so the numbers agree with the numpy path to rounding
(the 3 x 3 and 4 x 4 solves of the contact solvers are written out here, where numpy calls LAPACK).

Two entry points run the same per-sample loop `_samples`, so their results are bit-identical:
`evaluate_rows` (serial; `RoverModel.step` and short inputs) and `evaluate_rows_parallel` (the
samples in chunks on numba's threads, NUMBA_NUM_THREADS of them, by default the CPU count, each
chunk with its own Workspace; `RoverModel.evaluate` from PARALLEL_MIN_SAMPLES samples on).
Only the parallel one loads numba's threading layer (OpenMP here) and starts its threads, at its
first call; a process that only steps (the node) never does. Each compiles at its first call.

Errors: a sample that would make the numpy path raise (ContactError from the geometry checks or a
degenerate solve, the non-finite check of `_evaluate`, or a non-finite / out-of-range input) gets
a non-zero status (STATUS_*); the caller then runs the numpy path on the whole input, which
raises the error and message of today. The kernels keep no state; the compiled code is cached
beside this module (numba cache=True; if that directory is read-only numba uses the user's cache
directory, and if neither is writable the kernels compile in memory: `_cache_available`).
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba as nb
import numpy as np

from rover_stability.model.attitude import HINT_NO_CONTACT
from rover_stability.model.contact import (
    _CANDIDATE_USES,
    _CASE_TABLE,
    _MINOR_COLUMNS,
    _SYM_A,
    _SYM_B,
    DIAGONAL_PAIRS,
    EDGE_PAIRS,
    EDGE_SPLIT_AXIS,
    THESIS_TOL,
)
from rover_stability.model.contact import (
    _MINOR_SIGN as _MINOR_SIGN_COLUMN,
)
from rover_stability.model.dynamics import _ARM_LINK, _BODIES, _FRONT, _PARENT, _REAR, _SIDE
from rover_stability.model.margins import EDGE_MOMENT_AXIS, EDGE_SIGMA
from rover_stability.model.support import SIDE_TOLERANCE

#: Per-sample status (0: computed; otherwise the numpy path must run and raise).
STATUS_OK, STATUS_INPUT, STATUS_GEOMETRY, STATUS_CONTACT, STATUS_NON_FINITE = 0, 1, 2, 3, 4

def _probe() -> None:
    """A function of this file for `_cache_available`."""


def _cache_available() -> bool:
    """Whether numba can cache this file's compiled code: in __pycache__ beside it or, when that
    is read-only, in the user's cache directory. When neither is writable the kernels compile
    in memory in every process (numba would refuse cache=True at decoration)."""
    try:
        nb.njit(cache=True)(_probe)
    except RuntimeError:
        return False
    return True


_JIT: dict[str, Any] = dict(cache=_cache_available(), fastmath=False, error_model="numpy", nogil=True)
#: The per-sample code allocates nothing (the scratch arrays come from `_workspace`): compiled
#: without numba's reference counting (_nrt=False), which would otherwise cost an atomic
#: increment and decrement for every array view (about a third of the time).
_JIT_NO_NRT: dict[str, Any] = dict(_JIT, _nrt=False)
#: Signs of the null vector's minors (contact._MINOR_SIGN) as a flat array.
_MINOR_SIGN = _MINOR_SIGN_COLUMN[:, 0].copy()
#: Tipping candidates (contact._CANDIDATE_WHEELS): 4 edges, 2 diagonals, then the 4 single wheels.
_N_CANDIDATES = _CANDIDATE_USES.shape[0]
_USES = _CANDIDATE_USES.astype(np.bool_)
_CASES = _CASE_TABLE.astype(np.uint8)


# --- the kernel's named structures -------------------------------------------------------------
# numba takes (and builds) typing.NamedTuple classes of arrays and scalars as it takes tuples:
# each field is read by name at no cost. They are defined here, beside the code that reads them,
# so that numba's cache (keyed on this file) recompiles when one changes. RoverModel builds the
# rover's KernelParams once (rover_model._kernel_params) and a KernelInput per call
# (rover_model._kernel_input); the kernels allocate KernelOutput (`_outputs`) and each serial call
# or parallel chunk its Workspace (`_workspace`).

class KernelParams(NamedTuple):
    """The rover and the layouts the kernel needs, fixed for one RoverModel.

    thesis: the `thesis` dynamics convention (else `physical`); dh (5, 4) per joint rows
    theta_offset, a, d, cos(alpha), sin(alpha); rc (5, 3) link centres of mass (m), masses (5,) kg,
    inertia (5, 3, 3) kg m^2 (rover_parameters); gravity m/s^2, inertial_sign (dynamics.inertial_sign),
    total_mass kg. Layouts (rover_model): leg_sign (4,) frames.THESIS_LEG_SIGN; leg_joints (4, 4)
    the frames.JOINTS column of each thesis leg's joint; wheel_order (4,) the physical wheel of each
    thesis leg; attitude_order (3,) REP [roll, pitch, yaw] -> thesis [psi, phi, theta]; axis_order
    (3,) REP axes -> thesis axes; first_row (20,) the first output row of each of ROW_SOURCES;
    edge_pairs (6, 2) support.PAIRS in thesis leg order (an argument, not a global: numba's cache
    would keep a changed global of another module); n_rows output rows; n_checked the rows checked
    for finiteness."""

    thesis: bool
    dh: np.ndarray
    rc: np.ndarray
    masses: np.ndarray
    inertia: np.ndarray
    gravity: float
    inertial_sign: float
    total_mass: float
    leg_sign: np.ndarray
    leg_joints: np.ndarray
    wheel_order: np.ndarray
    attitude_order: np.ndarray
    axis_order: np.ndarray
    first_row: np.ndarray
    edge_pairs: np.ndarray
    n_rows: int
    n_checked: int


class KernelInput(NamedTuple):
    """The ModelInput arrays, C-contiguous, sample-first, REP 103 axes, physical wheel order,
    frames.JOINTS: joint_position/velocity/acceleration (N, 12) rad, rad/s, rad/s^2;
    ground_height (N, 4) m, slope_longitudinal/lateral (N, 4) rad, contact_hint (N, 4) uint8;
    attitude [roll, pitch, yaw] (N, 3) rad (the kinematic one when the input has none);
    angular_velocity/acceleration, linear_acceleration (N, 3) (any finite array, e.g. zeros (1, 3),
    where the matching has_* is False)."""

    joint_position: np.ndarray
    joint_velocity: np.ndarray
    joint_acceleration: np.ndarray
    ground_height: np.ndarray
    slope_longitudinal: np.ndarray
    slope_lateral: np.ndarray
    contact_hint: np.ndarray
    attitude: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray
    linear_acceleration: np.ndarray
    has_angular_velocity: bool
    has_angular_acceleration: bool
    has_linear_acceleration: bool


class KernelOutput(NamedTuple):
    """rows (n_rows, N) (thesis frames and order, the attitude's psi as given; layout
    rover_model._output_layout), in_contact (4, N) bool (thesis order), case (N,) uint8 and
    status (N,) int8 (STATUS_*; where it is not 0 the sample's other outputs are undefined)."""

    rows: np.ndarray
    in_contact: np.ndarray
    case: np.ndarray
    status: np.ndarray


class Workspace(NamedTuple):
    """`_samples`' scratch arrays, one set per serial call or parallel chunk (`_workspace`).
    Names as in the numpy path; thesis frames and leg order; [leg, joint] or [leg, frame]."""

    q: np.ndarray          # (4, 4) joint positions, velocities, accelerations per leg
    qd: np.ndarray
    qdd: np.ndarray
    bz: np.ndarray         # (4,) longitudinal and lateral slopes per wheel
    by: np.ndarray
    allowed: np.ndarray    # (4,) bool: the wheel may carry load (hint != no contact)
    att: np.ndarray        # (3,) thesis attitude [psi, phi, theta]
    m3: np.ndarray         # (4, 3, 3) scratch of _attitude_rotation
    A: np.ndarray          # (3, 3) A_U_OR
    w0: np.ndarray         # (3,) platform angular velocity, acceleration, linear acceleration
    wd0: np.ndarray
    a0: np.ndarray
    R: np.ndarray          # (4, 5, 3, 3) frame rotations
    o: np.ndarray          # (4, 5, 3) frame origins
    com: np.ndarray        # (4, 5, 3) link centres of mass
    local: np.ndarray      # (3, 3) one joint's DH rotation
    w: np.ndarray          # (4, 5, 3) link angular velocities, accelerations, com accelerations
    wd: np.ndarray
    ac: np.ndarray
    x: np.ndarray          # (3,) scratch vectors
    y: np.ndarray
    arm: np.ndarray
    acc: np.ndarray        # (9, 3) the recursion's arm accelerations
    a_o: np.ndarray        # (5, 3) frame-origin accelerations of one leg
    Y: np.ndarray          # (4 kinds, 4, 5, 3) link loads
    fg: np.ndarray         # (3,) gravity and inertial force of one link, I w, I w', w x I w
    fi: np.ndarray
    Iw: np.ndarray
    Iwd: np.ndarray
    t: np.ndarray
    S: np.ndarray          # (4, 3) the loads' sums (gravity, inertial, torque moments; force)
    M: np.ndarray          # (3,) applied moment
    n: np.ndarray          # (4, 3) surface normals
    Mc: np.ndarray         # (4, 3) applied moment about each contact
    nu: np.ndarray         # (3,) support-plane normal
    edges: np.ndarray      # (4, 4) edge forces, and the thesis solver's copy
    edges2: np.ndarray
    Ab: np.ndarray         # (3, 4), (3,) the support plane's balance A N = b
    bb: np.ndarray
    N: np.ndarray          # (4,) normal forces
    fc: np.ndarray         # (4, 3) contact forces, p x f
    pxf: np.ndarray
    uf: np.ndarray         # (3,) universal force, moment of the normal forces, universal moment
    mn: np.ndarray
    um: np.ndarray
    crit_vec: np.ndarray   # (3,) one edge's critical moment vector
    s: np.ndarray          # (_SCRATCH_ROWS, 8) the contact solvers' scratch
    cands: np.ndarray      # (_N_CANDIDATES, 4) tipping candidates
    G: np.ndarray          # (3, 4, 4) the thesis solver's lever terms
    link: np.ndarray       # (4, 5, 2, 3) link loads [force, moment] for the joint torques
    sub: np.ndarray        # (4, 4, 2, 3) loads outboard of each joint
    W: np.ndarray          # (3,) scratch of _joint_torques


# --- scalar helpers (numpy's semantics: maximum/minimum propagate NaN from either side) ---------

@nb.njit(**_JIT_NO_NRT)
def _fmax(a: float, b: float) -> float:
    """numpy.maximum(a, b)."""
    return a if (a >= b or a != a) else b


@nb.njit(**_JIT_NO_NRT)
def _fmin(a: float, b: float) -> float:
    """numpy.minimum(a, b)."""
    return a if (a <= b or a != a) else b


@nb.njit(**_JIT_NO_NRT)
def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """(a0 b0 + a1 b1) + a2 b2 for 3-vectors (vec3.dot)."""
    return (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]


@nb.njit(**_JIT_NO_NRT)
def _cross(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out = a x b for 3-vectors (vec3.cross; out must not alias a or b)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@nb.njit(**_JIT_NO_NRT)
def _matmul(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out = a b for 3 x 3 matrices [row, column] (vec3.matmul)."""
    for i in range(3):
        for k in range(3):
            out[i, k] = (a[i, 0] * b[0, k] + a[i, 1] * b[1, k]) + a[i, 2] * b[2, k]


@nb.njit(**_JIT_NO_NRT)
def _matvec(m: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    """out = m v (vec3.matvec)."""
    for i in range(3):
        out[i] = (m[i, 0] * v[0] + m[i, 1] * v[1]) + m[i, 2] * v[2]


@nb.njit(**_JIT_NO_NRT)
def _matTvec(m: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    """out = m^T v (vec3.matTvec)."""
    for i in range(3):
        out[i] = (m[0, i] * v[0] + m[1, i] * v[1]) + m[2, i] * v[2]


@nb.njit(**_JIT_NO_NRT)
def _attitude_rotation(att: np.ndarray, out: np.ndarray, rx: np.ndarray, ry: np.ndarray, rz: np.ndarray,
                       tmp: np.ndarray) -> None:
    """A_U_OR = roty(phi) rotz(theta) rotx(psi) for the thesis attitude [psi, phi, theta] (3,)
    (kinematics.attitude_rotation_soa); rx, ry, rz, tmp are 3 x 3 scratch."""
    c, s = math.cos(att[0]), math.sin(att[0])
    rx[0, 0], rx[0, 1], rx[0, 2] = 1.0, 0.0, 0.0
    rx[1, 0], rx[1, 1], rx[1, 2] = 0.0, c, -s
    rx[2, 0], rx[2, 1], rx[2, 2] = 0.0, s, c
    c, s = math.cos(att[1]), math.sin(att[1])
    ry[0, 0], ry[0, 1], ry[0, 2] = c, 0.0, s
    ry[1, 0], ry[1, 1], ry[1, 2] = 0.0, 1.0, 0.0
    ry[2, 0], ry[2, 1], ry[2, 2] = -s, 0.0, c
    c, s = math.cos(att[2]), math.sin(att[2])
    rz[0, 0], rz[0, 1], rz[0, 2] = c, -s, 0.0
    rz[1, 0], rz[1, 1], rz[1, 2] = s, c, 0.0
    rz[2, 0], rz[2, 1], rz[2, 2] = 0.0, 0.0, 1.0
    _matmul(ry, rz, tmp)
    _matmul(tmp, rx, out)


# --- contact (contact.py; per sample: points p and normals n (4 wheels, 3), moments about the
# contacts Mc (4, 3), support-plane normal nu (3,)) ---------------------------------------------

@nb.njit(**_JIT_NO_NRT)
def _pair_forces(p: np.ndarray, n: np.ndarray, Mc: np.ndarray, nu: np.ndarray, pairs: np.ndarray,
                 axes: np.ndarray, fixed_axes: bool, out: np.ndarray, s: np.ndarray) -> bool:
    """contact._pair_forces: normal forces (P, 4) into `out` when only the two wheels of each
    pair (P, 2) carry load, each balanced about the other's contact along the U axis axes[k]
    (fixed_axes) or u = nu x (p_b - p_a). False (out undefined) on a lever arm below 1e-12.
    s: scratch (_SCRATCH_ROWS, 8), rows 0-4."""
    n_pairs = pairs.shape[0]
    den, num, d, g, u = s[0], s[1], s[2], s[3], s[4]
    for k in range(n_pairs):
        a, b = pairs[k, 0], pairs[k, 1]
        if not fixed_axes:
            for c in range(3):
                d[c] = p[a, c] - p[b, c]
            _cross(d, nu, u)
            un = math.sqrt(_dot(u, u))
            for c in range(3):
                u[c] = u[c] / un
        for side in range(2):
            this, other = (a, b) if side == 0 else (b, a)
            for c in range(3):
                d[c] = p[this, c] - p[other, c]
            _cross(d, n[this], g)
            i = side * n_pairs + k
            if fixed_axes:
                den[i] = g[axes[k]]
                num[i] = Mc[other, axes[k]]
            else:
                den[i] = _dot(g, u)
                num[i] = _dot(Mc[other], u)
    for i in range(2 * n_pairs):
        if abs(den[i]) < 1e-12:
            return False
    out[:] = 0.0
    for k in range(n_pairs):
        out[k, pairs[k, 0]] = _fmax(-num[k] / den[k], 0.0)
        out[k, pairs[k, 1]] = _fmax(-num[n_pairs + k] / den[n_pairs + k], 0.0)
    return True


@nb.njit(**_JIT_NO_NRT)
def _residual_row(A: np.ndarray, b: np.ndarray, N: np.ndarray, r: int) -> float:
    """Row r of A N - b (contact._residual: the sum in wheel order)."""
    return (((A[r, 0] * N[0] + A[r, 1] * N[1]) + A[r, 2] * N[2]) + A[r, 3] * N[3]) - b[r]


@nb.njit(**_JIT_NO_NRT)
def _tipping(A: np.ndarray, b: np.ndarray, length: float, allowed: np.ndarray, edges: np.ndarray,
             p: np.ndarray, n: np.ndarray, F: np.ndarray, Mc: np.ndarray, nu: np.ndarray,
             N: np.ndarray, cands: np.ndarray, s: np.ndarray) -> bool:
    """contact._tipping: N (4,) := the allowed candidate (edges (4, 4), diagonals, single
    wheels) with the smallest weighted imbalance. False on a degenerate diagonal.
    cands: scratch (_N_CANDIDATES, 4); s: scratch (rows 0-4)."""
    cands[:] = 0.0
    for e in range(4):
        for w in range(4):
            cands[e, w] = edges[e, w]
    if not _pair_forces(p, n, Mc, nu, DIAGONAL_PAIRS, EDGE_SPLIT_AXIS, False, cands[4:6], s):
        return False
    fnu = _dot(F, nu)
    for w in range(4):
        cands[6 + w, w] = _fmax(-fnu / _dot(n[w], nu), 0.0)
    best, best_res = 0, np.inf
    for c in range(_N_CANDIDATES):
        usable = True
        for w in range(4):
            if _USES[c, w] and not allowed[w]:
                usable = False
        res = np.inf
        if usable:
            r0 = abs(_residual_row(A, b, cands[c], 0))
            r1 = abs(_residual_row(A, b, cands[c], 1))
            r2 = abs(_residual_row(A, b, cands[c], 2))
            res = r0 + (r1 + r2) / length
        if c == 0 or res < best_res or (res != res and best_res == best_res):   # numpy.argmin
            best, best_res = c, res
    finite = math.isfinite(best_res)
    for w in range(4):
        N[w] = cands[best, w] if finite else 0.0
    return True


@nb.njit(**_JIT_NO_NRT)
def _gram_adjugate(A: np.ndarray, AAt: np.ndarray, adj: np.ndarray) -> float:
    """The support plane's balance A (3, 4): AAt = A A^T (3, 3), adj its adjugate (adj[:, i] =
    AAt[:, i+1] x AAt[:, i+2]); returns det(A A^T). The one place of this arithmetic (the
    contact solve here and the envelope's feasibility, envelope_kernel.py)."""
    for i in range(3):
        for j in range(3):
            AAt[i, j] = ((A[i, 0] * A[j, 0] + A[i, 1] * A[j, 1]) + A[i, 2] * A[j, 2]) + A[i, 3] * A[j, 3]
    for i in range(3):
        c1, c2 = (i + 1) % 3, (i + 2) % 3
        adj[0, i] = AAt[1, c1] * AAt[2, c2] - AAt[2, c1] * AAt[1, c2]
        adj[1, i] = AAt[2, c1] * AAt[0, c2] - AAt[0, c1] * AAt[2, c2]
        adj[2, i] = AAt[0, c1] * AAt[1, c2] - AAt[1, c1] * AAt[0, c2]
    return (AAt[0, 0] * adj[0, 0] + AAt[1, 0] * adj[1, 0]) + AAt[2, 0] * adj[2, 0]


@nb.njit(**_JIT_NO_NRT)
def _null_component(A: np.ndarray, w: int, c0: np.ndarray, c1: np.ndarray, c2: np.ndarray,
                    x: np.ndarray) -> float:
    """Wheel w's component of the (unnormalised) null vector of A (3, 4): its signed 3x3 minor
    (_MINOR_COLUMNS, _MINOR_SIGN). c0, c1, c2, x: (3,) scratch."""
    for r in range(3):
        c0[r] = A[r, _MINOR_COLUMNS[w, 0]]
        c1[r] = A[r, _MINOR_COLUMNS[w, 1]]
        c2[r] = A[r, _MINOR_COLUMNS[w, 2]]
    _cross(c1, c2, x)
    return _MINOR_SIGN[w] * _dot(c0, x)


@nb.njit(**_JIT_NO_NRT)
def _solve_general(A: np.ndarray, b: np.ndarray, length: float, allowed: np.ndarray, edges: np.ndarray,
                   have_edges: bool, p: np.ndarray, n: np.ndarray, F: np.ndarray, Mc: np.ndarray,
                   nu: np.ndarray, N: np.ndarray, cands: np.ndarray, s: np.ndarray) -> bool:
    """contact._solve_general for one sample: the support plane's balance A (3, 4) N = b (3,),
    the minimum-norm N >= 0 (N = 0 where not allowed) or, if none, the tipping candidate; edge
    forces (4, 4) for the tipping fallback (computed into `edges` with u = nu x edge unless
    have_edges). Writes N (4,); False where the numpy path raises ContactError.
    cands, s: scratch (s rows 0-10)."""
    AAt, adj = s[5:8], s[8:11]
    det = _gram_adjugate(A, AAt, adj)
    if abs(det) < 1e-18:
        return False
    y, N0, v, c0, c1, c2, x, ratio = s[5, 3:6], s[6, 3:7], s[7, 3:7], s[8, 3:6], s[9, 3:6], s[10, 3:6], s[4], s[3]
    for i in range(3):
        y[i] = ((adj[i, 0] * b[0] + adj[i, 1] * b[1]) + adj[i, 2] * b[2]) / det
    for w in range(4):
        N0[w] = (A[0, w] * y[0] + A[1, w] * y[1]) + A[2, w] * y[2]
        v[w] = _null_component(A, w, c0, c1, c2, x)
    vn = math.sqrt(((v[0] * v[0] + v[1] * v[1]) + v[2] * v[2]) + v[3] * v[3])
    for w in range(4):
        v[w] = v[w] / vn
    scale = _fmax(abs(b[0]), 1e-12)
    tol = 1e-12 * scale
    every = allowed[0] and allowed[1] and allowed[2] and allowed[3]
    lo, hi = -np.inf, np.inf
    ratio[:4] = 0.0
    bad_zero = False
    n_off, off_idx = 0, -1
    for w in range(4):
        vpos, vneg = v[w] > 1e-12, v[w] < -1e-12
        if vpos or vneg:
            ratio[w] = -N0[w] / v[w]
        if allowed[w]:
            lo = _fmax(lo, ratio[w] if vpos else -np.inf)
            hi = _fmin(hi, ratio[w] if vneg else np.inf)
            bad_zero = bad_zero or (not (vpos or vneg) and N0[w] < -tol)
        else:
            n_off += 1
            if off_idx < 0:
                off_idx = w
    t = _fmin(_fmax(0.0, lo), hi)
    if every:
        feasible = lo <= hi + 1e-9 * _fmax(abs(t), 1.0) and not bad_zero
    else:
        off_zero = not (v[off_idx] > 1e-12 or v[off_idx] < -1e-12)
        off_ok = not off_zero or abs(N0[off_idx]) <= tol
        if n_off == 1 and not off_zero:
            t = ratio[off_idx]
        eps = 1e-9 * _fmax(abs(t), 1.0)
        feasible = (lo <= hi + eps and not bad_zero
                    and n_off == 1 and off_ok and t >= lo - eps and t <= hi + eps)
    for w in range(4):
        Nw = _fmax(N0[w] + t * v[w], 0.0) if allowed[w] else 0.0
        N[w] = 0.0 if Nw <= tol else Nw
    if feasible:
        return True
    if not have_edges and not _pair_forces(p, n, Mc, nu, EDGE_PAIRS, EDGE_SPLIT_AXIS, False, edges, s):
        return False
    return _tipping(A, b, length, allowed, edges, p, n, F, Mc, nu, N, cands, s)


@nb.njit(**_JIT_NO_NRT)
def _three_legs(G: np.ndarray, Mc: np.ndarray, H: np.ndarray, Fx: float, a: int, b: int, c: int,
                N: np.ndarray, s: np.ndarray) -> None:
    """contact._three_legs: the listing's 4 x 4 three-leg system (rows: y_U moments about
    contact a, z_U moments about b and c, the x_U force balance) solved by Gaussian elimination
    with partial pivoting into N (4,); NaN where |det| <= 1e-15 (contact._safe_solve).
    G[k, a, w], Mc[k, a]: component k first, as in contact.py. s: scratch (rows 11-15)."""
    K, r = s[11:15], s[15]
    for w in range(4):
        K[0, w], K[1, w], K[2, w], K[3, w] = G[1, a, w], G[2, b, w], G[2, c, w], H[w]
    r[0], r[1], r[2], r[3] = -Mc[1, a], -Mc[2, b], -Mc[2, c], -Fx
    det = 1.0
    for col in range(4):
        piv = col
        for row in range(col + 1, 4):
            if abs(K[row, col]) > abs(K[piv, col]):
                piv = row
        if piv != col:
            det = -det
            for k in range(4):
                K[col, k], K[piv, k] = K[piv, k], K[col, k]
            r[col], r[piv] = r[piv], r[col]
        det *= K[col, col]
        for row in range(col + 1, 4):
            f = K[row, col] / K[col, col]
            for k in range(col + 1, 4):
                K[row, k] -= f * K[col, k]
            r[row] -= f * r[col]
    if not abs(det) > 1e-15:
        N[:] = np.nan
        return
    for row in range(3, -1, -1):
        s = r[row]
        for k in range(row + 1, 4):
            s -= K[row, k] * N[k]
        N[row] = s / K[row, row]


@nb.njit(**_JIT_NO_NRT)
def _solve_thesis(A: np.ndarray, b: np.ndarray, length: float, allowed: np.ndarray, p: np.ndarray,
                  n: np.ndarray, F: np.ndarray, Mc: np.ndarray, nu: np.ndarray, roll: float, pitch: float,
                  N: np.ndarray, G: np.ndarray, edges: np.ndarray, cands: np.ndarray, s: np.ndarray) -> bool:
    """contact._solve_thesis for one sample (the listing's cases, its constraint handling, the
    general solver for what it does not cover). Writes N (4,); False where numpy raises.
    G (3, 4, 4), edges (4, 4), cands, s: scratch (s rows 0-20).
    G[k, a, w] = ((p_w - p_a) x n_w)_k * allowed_w and MC[k, a] = Mc[a, k], as in contact.py."""
    MC, d, g = s[16:19], s[19], s[20]
    for a in range(4):
        for k in range(3):
            MC[k, a] = Mc[a, k]
        for w in range(4):
            for k in range(3):
                d[k] = p[w, k] - p[a, k]
            _cross(d, n[w], g)
            m = 1.0 if allowed[w] else 0.0
            for k in range(3):
                G[k, a, w] = g[k] * m
    H = n[:, 0]
    Fx = F[0]
    tR, tRR, tLF, tLR = allowed[0], allowed[1], allowed[2], allowed[3]
    all4 = tR and tRR and tLF and tLR
    roll_nz = abs(roll) >= THESIS_TOL
    pitch_nz = abs(pitch) >= THESIS_TOL
    N[:] = np.nan
    if all4 and roll_nz and not pitch_nz:
        a_rf = -MC[1, 2] / (G[1, 2, 0] + G[1, 2, 1])
        a_lf = -MC[1, 0] / (G[1, 0, 2] + G[1, 0, 3])
        N[0], N[1], N[2], N[3] = a_rf, a_rf, a_lf, a_lf
    elif all4 and not roll_nz:
        b_rf = -MC[2, 1] / (G[2, 1, 0] + G[2, 1, 2])
        b_rr = -MC[2, 0] / (G[2, 0, 1] + G[2, 0, 3])
        N[0], N[1], N[2], N[3] = b_rf, b_rr, b_rf, b_rr
    elif tR and tRR and not tLF and not tLR:
        N[0], N[1], N[2], N[3] = -MC[2, 1] / G[2, 1, 0], -MC[2, 0] / G[2, 0, 1], 0.0, 0.0
    elif not tR and not tRR and tLF and tLR:
        N[0], N[1], N[2], N[3] = 0.0, 0.0, -MC[2, 3] / G[2, 3, 2], -MC[2, 2] / G[2, 2, 3]
    elif tR and tRR and (tLF != tLR):
        _three_legs(G, MC, H, Fx, 0, 0, 1, N, s)
    elif (tR != tRR) and tLF and tLR:
        _three_legs(G, MC, H, Fx, 2, 2, 3, N, s)
    covered = True
    for w in range(4):
        covered = covered and math.isfinite(N[w])
        if abs(N[w]) < THESIS_TOL:
            N[w] = 0.0
    # constraints: the listing's if/elseif chain (an axle or a side out re-solves that case)
    rear_out = N[1] <= 0 and N[3] <= 0
    front_out = not rear_out and N[0] <= 0 and N[2] <= 0
    right_out = not rear_out and not front_out and N[0] <= 0 and N[1] <= 0
    left_out = not rear_out and not front_out and not right_out and N[2] <= 0 and N[3] <= 0
    if rear_out:
        N[0], N[1], N[2], N[3] = -MC[1, 2] / G[1, 2, 0], 0.0, -MC[1, 0] / G[1, 0, 2], 0.0
    elif front_out:
        N[0], N[1], N[2], N[3] = 0.0, -MC[1, 3] / G[1, 3, 1], 0.0, -MC[1, 1] / G[1, 1, 3]
    elif right_out:
        N[0], N[1], N[2], N[3] = 0.0, 0.0, -MC[2, 3] / G[2, 3, 2], -MC[2, 2] / G[2, 2, 3]
    elif left_out:
        N[0], N[1], N[2], N[3] = -MC[2, 1] / G[2, 1, 0], -MC[2, 0] / G[2, 0, 1], 0.0, 0.0
    ok = covered
    for w in range(4):
        fin = math.isfinite(N[w])
        ok = ok and fin
        N[w] = _fmax(N[w], 0.0) if fin else 0.0
    if ok:
        return True
    return _solve_general(A, b, length, allowed, edges, False, p, n, F, Mc, nu, N, cands, s)


@nb.njit(**_JIT_NO_NRT)
def _balance(p: np.ndarray, n: np.ndarray, F: np.ndarray, M: np.ndarray, nu: np.ndarray, A: np.ndarray,
             b: np.ndarray, s: np.ndarray) -> float:
    """contact._Geo.balance: the support plane's equations A (3, 4) N = b (3,) into A, b; returns
    the characteristic length, or NaN when the plane is vertical (ContactError in numpy).
    s: scratch (rows 21-29)."""
    P, lat, e_lat, e_lon, PxF, r, mom, MP, lengths = s[21], s[22], s[23], s[24], s[25], s[26], s[27], s[28], s[29]
    for c in range(3):
        P[c] = (((p[0, c] + p[1, c]) + p[2, c]) + p[3, c]) / 4.0
    for c in range(3):
        lat[c] = (1.0 if c == 2 else 0.0) - nu[2] * nu[c]
    lat_norm = math.sqrt(_dot(lat, lat))
    if lat_norm < 1e-9:
        return np.nan
    for c in range(3):
        e_lat[c] = lat[c] / lat_norm
    _cross(e_lat, nu, e_lon)
    _cross(P, F, PxF)
    for w in range(4):
        for c in range(3):
            r[c] = p[w, c] - P[c]
        _cross(r, n[w], mom)
        A[0, w] = _dot(n[w], nu)
        A[1, w] = _dot(mom, e_lon)
        A[2, w] = _dot(mom, e_lat)
        lengths[w] = math.sqrt(_dot(r, r))
    for c in range(3):
        MP[c] = M[c] - PxF[c]
    b[0] = -_dot(F, nu)
    b[1] = -_dot(MP, e_lon)
    b[2] = -_dot(MP, e_lat)
    return (((lengths[0] + lengths[1]) + lengths[2]) + lengths[3]) / 4.0


#: The sources of `rows` in the order of `first` (model._output_layout: the first row of each).
ROW_SOURCES: tuple[str, ...] = (
    "universal_force", "universal_moment", "moment_gravity", "moment_inertial", "moment_normal",
    "moment_joint_torque", "normal_force", "critical_moments", "margin", "joint_torques", "attitude",
    "critical_normal_forces", "balance_residual", "contact_points", "surface_normals", "centre_of_mass",
    "applied_force", "applied_moment", "edge_margin", "support")
(_UF, _UM, _MG, _MI, _MN, _MT, _NF, _CRIT, _MARG, _Q, _ATT, _EF, _RES, _CP, _SN, _COM, _AF,
 _AM, _EDGE, _SUP) = range(len(ROW_SOURCES))


@nb.njit(**_JIT_NO_NRT)
def _edge_side(p: np.ndarray, nu: np.ndarray, allowed: np.ndarray, a: int, b: int, x: np.ndarray,
               y: np.ndarray) -> float:
    """support._hull_edges of one pair (a, b): NaN when it is not an edge of the polygon of the
    allowed wheels, else its orientation (+1: the other allowed wheels on the right of a -> b seen
    along nu, -1 on its left, 0 none off the line). p (4, 3) contacts, nu (3,) the unit support
    normal, allowed (4,); x returns p_b - p_a, y scratch. The same operations in the same order
    (also the peer criteria's polygon: criteria/criteria_kernel.py)."""
    for c in range(3):
        x[c] = p[b, c] - p[a, c]
    right = False
    left = False
    for w in range(4):
        if w == a or w == b:
            continue
        for c in range(3):
            y[c] = p[w, c] - p[a, c]
        sw = (((y[1] * x[2] - y[2] * x[1]) * nu[0] + (y[2] * x[0] - y[0] * x[2]) * nu[1])
              + (y[0] * x[1] - y[1] * x[0]) * nu[2])
        right = right or (allowed[w] and sw > SIDE_TOLERANCE)
        left = left or (allowed[w] and sw < -SIDE_TOLERANCE)
    if not (allowed[a] and allowed[b]) or (right and left):
        return np.nan
    return 1.0 if right else (-1.0 if left else 0.0)


@nb.njit(**_JIT_NO_NRT)
def _edge_margins(p: np.ndarray, nu: np.ndarray, Mc: np.ndarray, allowed: np.ndarray, pairs: np.ndarray,
                  rows: np.ndarray, row: int, i: int, x: np.ndarray, y: np.ndarray) -> None:
    """support._edge_margins of one sample into rows[row:row + P, i]: p (4, 3) contacts, nu (3,)
    the unit support normal, Mc (4, 3) the applied moment about each contact (M - p_a x F),
    allowed (4,), pairs (P, 2) wheel pairs (thesis leg order); x, y scratch 3-vectors. The same
    operations in the same order."""
    for k in range(pairs.shape[0]):
        a, b = pairs[k, 0], pairs[k, 1]
        side = _edge_side(p, nu, allowed, a, b, x, y)
        if side != side:
            rows[row + k, i] = np.nan
            continue
        norm = math.sqrt(_dot(x, x))
        m = (Mc[a, 0] * (x[0] / norm) + Mc[a, 1] * (x[1] / norm)) + Mc[a, 2] * (x[2] / norm)
        rows[row + k, i] = m if side > 0.0 else (-m if side < 0.0 else -abs(m))


@nb.njit(**_JIT_NO_NRT)
def _put(rows: np.ndarray, row: int, i: int, v: np.ndarray) -> None:
    """rows[row + k, i] = v[k] for a 3-vector v."""
    rows[row, i], rows[row + 1, i], rows[row + 2, i] = v[0], v[1], v[2]


@nb.njit(**_JIT_NO_NRT)
def _samples(start: int, stop: int, inp: KernelInput, par: KernelParams, out: KernelOutput,
             ws: Workspace) -> None:
    """The samples start <= i < stop of `evaluate_rows` (see there) one by one, writing
    out.rows[:, i], out.in_contact[:, i], out.case[i] and out.status[i]; ws: the scratch arrays
    (`_workspace`), allocated once per call of the serial kernel and once per chunk (so per
    thread) of the parallel one. Both kernels run this same function, so their results are
    bit-identical."""
    jp, jv, ja = inp.joint_position, inp.joint_velocity, inp.joint_acceleration
    gh, sl, sla, hint = inp.ground_height, inp.slope_longitudinal, inp.slope_lateral, inp.contact_hint
    att_in, av, aa, la = inp.attitude, inp.angular_velocity, inp.angular_acceleration, inp.linear_acceleration
    has_av, has_aa, has_la = inp.has_angular_velocity, inp.has_angular_acceleration, inp.has_linear_acceleration
    thesis, dh, rc, masses, inertia = par.thesis, par.dh, par.rc, par.masses, par.inertia
    gravity, k_in, total_mass = par.gravity, par.inertial_sign, par.total_mass
    leg_sign, leg_joints, wheel_perm = par.leg_sign, par.leg_joints, par.wheel_order
    att_perm, vec_perm, first, edge_pairs = par.attitude_order, par.axis_order, par.first_row, par.edge_pairs
    n_checked = par.n_checked
    rows, in_contact, case, status = out.rows, out.in_contact, out.case, out.status
    q, qd, qdd, bz, by, allowed, att, m3, A = ws.q, ws.qd, ws.qdd, ws.bz, ws.by, ws.allowed, ws.att, ws.m3, ws.A
    w0, wd0, a0, R, o, com, local, w, wd, ac = ws.w0, ws.wd0, ws.a0, ws.R, ws.o, ws.com, ws.local, ws.w, ws.wd, ws.ac
    x, y, arm, acc, a_o, Y, fg, fi = ws.x, ws.y, ws.arm, ws.acc, ws.a_o, ws.Y, ws.fg, ws.fi
    Iw, Iwd, t, S, M, n, Mc, nu = ws.Iw, ws.Iwd, ws.t, ws.S, ws.M, ws.n, ws.Mc, ws.nu
    edges, edges2, Ab, bb, N, fc, pxf = ws.edges, ws.edges2, ws.Ab, ws.bb, ws.N, ws.fc, ws.pxf
    uf, mn, um, crit_vec, s, cands, G, link, sub, W = (ws.uf, ws.mn, ws.um, ws.crit_vec, ws.s, ws.cands, ws.G,
                                                       ws.link, ws.sub, ws.W)
    for i in range(start, stop):
        case[i] = 0
        for wl in range(4):
            in_contact[wl, i] = False
        # --- input checks (ModelInput.validated), then thesis order and frames (model._legs, _wheels, _vec)
        finite = True
        for k in range(12):
            finite = finite and math.isfinite(jp[i, k]) and math.isfinite(jv[i, k]) and math.isfinite(ja[i, k])
        for wl in range(4):
            finite = finite and math.isfinite(gh[i, wl]) and math.isfinite(sl[i, wl]) and math.isfinite(sla[i, wl])
            finite = finite and hint[i, wl] <= 2
        for k in range(3):
            finite = finite and math.isfinite(att_in[i, k])
            finite = finite and (not has_av or math.isfinite(av[i, k])) and (not has_aa or math.isfinite(aa[i, k]))
            finite = finite and (not has_la or math.isfinite(la[i, k]))
        if not finite:
            status[i] = STATUS_INPUT
            continue
        for l in range(4):
            for j in range(4):
                q[l, j] = jp[i, leg_joints[l, j]]
                qd[l, j] = jv[i, leg_joints[l, j]]
                qdd[l, j] = ja[i, leg_joints[l, j]]
        for wl in range(4):
            bz[wl] = sl[i, wheel_perm[wl]]
            by[wl] = sla[i, wheel_perm[wl]]
            allowed[wl] = hint[i, wheel_perm[wl]] != HINT_NO_CONTACT
        for k in range(3):
            att[k] = att_in[i, att_perm[k]]
        yaw_reported = att[0]
        # --- heading removal: the compiled mirror of attitude.remove_heading_thesis and
        # rotate_about_vertical_thesis (attitude.remove_heading, rotate_about_vertical in thesis
        # axes: REP x, y, z = thesis 1, 2, 0), the same operations in the same order
        _attitude_rotation(att, A, m3[0], m3[1], m3[2], m3[3])
        psi = math.atan2(A[1, 2], A[2, 2])              # attitude.heading
        ch, sh = 1.0, 0.0
        if psi != 0.0:
            ch, sh = math.cos(psi), math.sin(psi)
            r10 = ch * A[1, 0] - sh * A[2, 0]           # attitude.remove_heading, column 0
            r00, r20 = A[0, 0], sh * A[1, 0] + ch * A[2, 0]
            att[0] = 0.0
            att[1] = math.atan2(-r20, r00)
            att[2] = math.atan2(r10, math.hypot(r00, r20))
            _attitude_rotation(att, A, m3[0], m3[1], m3[2], m3[3])
        w0[:] = 0.0
        wd0[:] = 0.0
        if not thesis and has_av:
            v0, v1, v2 = av[i, vec_perm[0]], av[i, vec_perm[1]], av[i, vec_perm[2]]
            w0[0], w0[1], w0[2] = (v0, ch * v1 - sh * v2, sh * v1 + ch * v2) if psi != 0.0 else (v0, v1, v2)
        if not thesis and has_aa:
            v0, v1, v2 = aa[i, vec_perm[0]], aa[i, vec_perm[1]], aa[i, vec_perm[2]]
            wd0[0], wd0[1], wd0[2] = (v0, ch * v1 - sh * v2, sh * v1 + ch * v2) if psi != 0.0 else (v0, v1, v2)
        if has_la:
            v0, v1, v2 = la[i, vec_perm[0]], la[i, vec_perm[1]], la[i, vec_perm[2]]
            a0[0], a0[1], a0[2] = (v0, ch * v1 - sh * v2, sh * v1 + ch * v2) if psi != 0.0 else (v0, v1, v2)
        else:
            a_fwd = dh[1, 3] * (qdd[0, 3] - qdd[2, 3]) / 2.0
            for c in range(3):
                a0[c] = a_fwd * A[c, 1]
        # --- kinematics (kinematics.frames_soa): R (4 legs, 5 frames, 3, 3), o, com (4, 5, 3)
        pitch = att[2]
        for l in range(4):
            o[l, 0] = 0.0
            for r in range(3):
                R[l, 0, r, 0] = A[r, 0]
                R[l, 0, r, 1] = A[r, 1] * leg_sign[l]
                R[l, 0, r, 2] = A[r, 2] * leg_sign[l]
            for j in range(4):
                if j < 3:
                    theta = q[l, j] + dh[0, j]
                else:
                    theta = (-q[l, 0] - q[l, 2]) + leg_sign[l] * (bz[l] - pitch)
                ct, st = math.cos(theta), math.sin(theta)
                ca, sa = dh[3, j], dh[4, j]
                local[0, 0], local[0, 1], local[0, 2] = ct, st * -ca, st * sa
                local[1, 0], local[1, 1], local[1, 2] = st, ct * ca, ct * -sa
                local[2, 0], local[2, 1], local[2, 2] = 0.0, sa, ca
                _matmul(R[l, j], local, R[l, j + 1])
                for c in range(3):
                    o[l, j + 1, c] = o[l, j, c] + (R[l, j + 1, c, 0] * dh[1, j] + R[l, j, c, 2] * dh[2, j])
            for j in range(5):
                _matvec(R[l, j], rc[j], com[l, j])
                for c in range(3):
                    com[l, j, c] = o[l, j, c] + com[l, j, c]
        # --- forward recursion (dynamics._forward_recursion): w, w' (4, 5, 3), a_com (4, 5, 3)
        for l in range(4):
            for c in range(3):
                w[l, 0, c] = w0[c]
                wd[l, 0, c] = wd0[c]
            for j in range(4):
                z = R[l, j, :, 2]
                _cross(w[l, j], z, x)
                for c in range(3):
                    w[l, j + 1, c] = w[l, j, c] + z[c] * qd[l, j]
                    wd[l, j + 1, c] = (wd[l, j, c] + z[c] * qdd[l, j]) + x[c] * qd[l, j]
            for k in range(9):
                lk = _ARM_LINK[k]
                for c in range(3):
                    arm[c] = com[l, k, c] - o[l, _PARENT[k], c] if k < 5 else o[l, k - 4, c] - o[l, k - 5, c]
                _cross(w[l, lk], arm, x)
                _cross(wd[l, lk], arm, y)
                _cross(w[l, lk], x, acc[k])
                for c in range(3):
                    acc[k, c] += y[c]
            for c in range(3):
                a_o[0, c] = a0[c]
            for j in range(1, 5):
                for c in range(3):
                    a_o[j, c] = a_o[j - 1, c] + acc[4 + j, c]
            for k in range(5):
                for c in range(3):
                    ac[l, k, c] = a_o[_PARENT[k], c] + acc[k, c]
        # --- link loads (dynamics._link_loads): Y (4 kinds [c x m g, c x k m a_c, tau, f], 4, 5, 3)
        for l in range(4):
            for j in range(5):
                Rlj = R[l, j]
                _matTvec(Rlj, w[l, j], x)
                _matvec(inertia[j], x, y)
                _matvec(Rlj, y, Iw)
                _matTvec(Rlj, wd[l, j], x)
                _matvec(inertia[j], x, y)
                _matvec(Rlj, y, Iwd)
                fg[0], fg[1], fg[2] = masses[j] * -gravity, 0.0, 0.0
                km = k_in * masses[j]
                for c in range(3):
                    fi[c] = km * ac[l, j, c]
                _cross(com[l, j], fg, Y[0, l, j])
                _cross(com[l, j], fi, Y[1, l, j])
                _cross(w[l, j], Iw, t)
                for c in range(3):
                    Y[2, l, j, c] = k_in * (t[c] + Iwd[c])
                    Y[3, l, j, c] = fg[c] + fi[c]
        # sums over the bodies, in blocks of 7 (vec3.sum_axis)
        n_bodies = _BODIES.shape[0]
        for kind in range(4):
            for c in range(3):
                total, part = 0.0, 0.0
                for idx in range(n_bodies):
                    xb = Y[kind, _BODIES[idx] // 5, _BODIES[idx] % 5, c]
                    if idx % 7 == 0:
                        if idx > 0:
                            total = part if idx == 7 else total + part
                        part = xb
                    else:
                        part = part + xb
                S[kind, c] = part if n_bodies <= 7 else total + part
        F = S[3]
        for c in range(3):
            M[c] = (S[0, c] + S[1, c]) + S[2, c]
        # --- contact geometry (kinematics.surface_normals_soa, contact._check_geometry, _Geo)
        p = o[:, 4]                                     # (4, 3)
        for wl in range(4):
            cz, sz, cy, sy = math.cos(bz[wl]), math.sin(bz[wl]), math.cos(by[wl]), math.sin(by[wl])
            n[wl, 0], n[wl, 1], n[wl, 2] = cy * cz, sz, -sy * cz
        coincide = False
        for a in range(4):
            for b2 in range(a + 1, 4):
                for c in range(3):
                    x[c] = p[a, c] - p[b2, c]
                coincide = coincide or math.sqrt(_dot(x, x)) < 1e-6
        if coincide or p[0, 1] <= p[1, 1] or p[2, 1] <= p[3, 1] or min(p[0, 2], p[1, 2]) <= max(p[2, 2], p[3, 2]):
            status[i] = STATUS_GEOMETRY
            continue
        for a in range(4):
            _cross(p[a], F, x)
            for c in range(3):
                Mc[a, c] = M[c] - x[c]
        for c in range(3):
            nu[c] = ((n[0, c] + n[1, c]) + n[2, c]) + n[3, c]
        nu_norm = math.sqrt(_dot(nu, nu))
        if nu_norm < 1e-9:
            status[i] = STATUS_CONTACT
            continue
        for c in range(3):
            nu[c] = nu[c] / nu_norm
        if not _pair_forces(p, n, Mc, nu, EDGE_PAIRS, EDGE_SPLIT_AXIS, thesis, edges, s):
            status[i] = STATUS_CONTACT
            continue
        length = _balance(p, n, F, M, nu, Ab, bb, s)
        if length != length:
            status[i] = STATUS_CONTACT
            continue
        if thesis:
            solved = _solve_thesis(Ab, bb, length, allowed, p, n, F, Mc, nu, att[1], att[2], N, G, edges2, cands, s)
        else:
            solved = _solve_general(Ab, bb, length, allowed, edges, True, p, n, F, Mc, nu, N, cands, s)
        if not solved:
            status[i] = STATUS_CONTACT
            continue
        # contact case (contact._classify)
        scale = _fmax(abs(bb[0]), 1e-12)
        code = 0
        for wl in range(4):
            in_contact[wl, i] = N[wl] > 0.0
            code += (1 << wl) if N[wl] > 0.0 else 0
        eq0, eq1, eq2, eq3 = (abs(N[_SYM_A[0]] - N[_SYM_B[0]]) <= 1e-9 * scale, abs(N[_SYM_A[1]] - N[_SYM_B[1]]) <= 1e-9 * scale,
                              abs(N[_SYM_A[2]] - N[_SYM_B[2]]) <= 1e-9 * scale, abs(N[_SYM_A[3]] - N[_SYM_B[3]]) <= 1e-9 * scale)
        case[i] = _CASES[code, 1 if ((eq0 and eq1) or (eq2 and eq3)) else 0]
        # --- universal wrench, joint torques, critical moments, margins (dynamics, stability)
        for wl in range(4):
            for c in range(3):
                fc[wl, c] = N[wl] * n[wl, c]
            _cross(p[wl], fc[wl], pxf[wl])
        for c in range(3):
            uf[c] = F[c] + (((fc[0, c] + fc[1, c]) + fc[2, c]) + fc[3, c])
            mn[c] = ((pxf[0, c] + pxf[1, c]) + pxf[2, c]) + pxf[3, c]
            um[c] = M[c] + mn[c]
        _joint_torques(R, o, com, Y, fc, pxf, first[_Q], rows, i, link, sub, x, W)
        for e in range(4):
            for c in range(3):
                crit_vec[c] = 0.0
            for wl in range(4):
                for c in range(3):
                    y[c] = edges[e, wl] * n[wl, c]
                _cross(p[wl], y, t)
                for c in range(3):
                    crit_vec[c] = t[c] if wl == 0 else crit_vec[c] + t[c]
            ax = EDGE_MOMENT_AXIS[e]
            crit = M[ax] + crit_vec[ax]
            rows[first[_CRIT] + e, i] = crit
            rows[first[_MARG] + e, i] = EDGE_SIGMA[e] * (um[ax] - crit)
        # --- the output rows (model._output_layout)
        _put(rows, first[_UF], i, uf)
        _put(rows, first[_UM], i, um)
        _put(rows, first[_MG], i, S[0])
        _put(rows, first[_MI], i, S[1])
        _put(rows, first[_MN], i, mn)
        _put(rows, first[_MT], i, S[2])
        for wl in range(4):
            rows[first[_NF] + wl, i] = N[wl]
            for e in range(4):
                rows[first[_EF] + 4 * e + wl, i] = edges[e, wl]
            for c in range(3):
                rows[first[_CP] + 4 * c + wl, i] = p[wl, c]
                rows[first[_SN] + 4 * c + wl, i] = n[wl, c]
        rows[first[_ATT], i], rows[first[_ATT] + 1, i], rows[first[_ATT] + 2, i] = yaw_reported, att[1], att[2]
        for r in range(3):
            rows[first[_RES] + r, i] = _residual_row(Ab, bb, N, r)
        _centre_of_mass(masses, total_mass, com, x)
        _put(rows, first[_COM], i, x)
        _put(rows, first[_AF], i, F)
        _put(rows, first[_AM], i, M)
        _edge_margins(p, nu, Mc, allowed, edge_pairs, rows, first[_EDGE], i, x, y)
        for wl in range(4):
            rows[first[_SUP] + wl, i] = 1.0 if allowed[wl] else 0.0
        finite = True
        for r in range(n_checked):
            finite = finite and math.isfinite(rows[r, i])
        if not finite:
            status[i] = STATUS_NON_FINITE
            continue
        status[i] = STATUS_OK


@nb.njit(**_JIT_NO_NRT)
def _joint_torques(R: np.ndarray, o: np.ndarray, com: np.ndarray, Y: np.ndarray, fc: np.ndarray,
                   pxf: np.ndarray, row: int, rows: np.ndarray, i: int, link: np.ndarray, sub: np.ndarray,
                   x: np.ndarray, W: np.ndarray) -> None:
    """dynamics._joint_torques: Q[leg, joint] = -z_{j-1} . (moment about o_{j-1} of the loads
    outboard of joint j) into rows[row + 4 leg + joint, i]. Loads as [force, moment about the
    origin] (2, 3); the side's differential and conjunctional links once, from its front leg.
    link (4, 5, 2, 3), sub (4, 4, 2, 3) [leg, joint, force/moment, comp], x, W (3,): scratch."""
    for l in range(4):
        for j in range(5):
            _cross(com[l, j], Y[3, l, j], x)
            for c in range(3):
                link[l, j, 0, c] = Y[3, l, j, c]
                link[l, j, 1, c] = x[c] + Y[2, l, j, c]
    for l in range(4):
        for c in range(3):
            sub[l, 3, 0, c] = link[l, 4, 0, c] + fc[l, c]
            sub[l, 3, 1, c] = link[l, 4, 1, c] + pxf[l, c]
            for k in range(2):
                sub[l, 2, k, c] = sub[l, 3, k, c] + link[l, 3, k, c]
    for s in range(2):
        front, rear = _FRONT[s], _REAR[s]
        for k in range(2):
            for c in range(3):
                w2 = (sub[front, 2, k, c] + sub[rear, 2, k, c]) + link[front, 2, k, c]
                w1 = w2 + link[front, 1, k, c]
                for l in range(4):
                    if _SIDE[l] == s:
                        sub[l, 1, k, c] = w2
                        sub[l, 0, k, c] = w1
    for l in range(4):
        for j in range(4):
            _cross(o[l, j], sub[l, j, 0], x)
            for c in range(3):
                W[c] = sub[l, j, 1, c] - x[c]
            rows[row + 4 * l + j, i] = -_dot(R[l, j, :, 2], W)


@nb.njit(**_JIT_NO_NRT)
def _centre_of_mass(masses: np.ndarray, total_mass: float, com: np.ndarray, out: np.ndarray) -> None:
    """kinematics.centre_of_mass_soa: the rover's centre of mass (3,) from the links' (4, 5, 3);
    shared links once (from the front legs 0 and 2)."""
    for c in range(3):
        total = masses[0] * com[0, 0, c]
        for front in (0, 2):
            total = (total + masses[1] * com[front, 1, c]) + masses[2] * com[front, 2, c]
        wl0 = masses[3] * com[0, 3, c] + masses[4] * com[0, 4, c]
        wl1 = masses[3] * com[1, 3, c] + masses[4] * com[1, 4, c]
        wl2 = masses[3] * com[2, 3, c] + masses[4] * com[2, 4, c]
        wl3 = masses[3] * com[3, 3, c] + masses[4] * com[3, 4, c]
        total = total + (((wl0 + wl1) + wl2) + wl3)
        out[c] = total / total_mass


#: Rows of the contact solvers' scratch array (see the helpers' docstrings).
_SCRATCH_ROWS = 32


@nb.njit(**_JIT)
def _workspace() -> Workspace:
    """The scratch arrays of `_samples` (allocated once per kernel call or chunk); the 3-vectors
    as rows of one array."""
    v3 = np.empty((16, 3))
    return Workspace(
        q=np.empty((4, 4)), qd=np.empty((4, 4)), qdd=np.empty((4, 4)), bz=np.empty(4), by=np.empty(4),
        allowed=np.empty(4, np.bool_), att=np.empty(3), m3=np.empty((4, 3, 3)), A=np.empty((3, 3)),
        w0=v3[0], wd0=v3[1], a0=v3[2], R=np.empty((4, 5, 3, 3)), o=np.empty((4, 5, 3)), com=np.empty((4, 5, 3)),
        local=np.empty((3, 3)), w=np.empty((4, 5, 3)), wd=np.empty((4, 5, 3)), ac=np.empty((4, 5, 3)),
        x=v3[3], y=v3[4], arm=v3[5], acc=np.empty((9, 3)), a_o=np.empty((5, 3)), Y=np.empty((4, 4, 5, 3)),
        fg=v3[6], fi=v3[7], Iw=v3[8], Iwd=v3[9], t=v3[10], S=np.empty((4, 3)), M=v3[11], n=np.empty((4, 3)),
        Mc=np.empty((4, 3)), nu=v3[12], edges=np.empty((4, 4)), edges2=np.empty((4, 4)), Ab=np.empty((3, 4)),
        bb=v3[13], N=np.empty(4), fc=np.empty((4, 3)), pxf=np.empty((4, 3)), uf=v3[14], mn=v3[15],
        um=np.empty(3), crit_vec=np.empty(3), s=np.empty((_SCRATCH_ROWS, 8)), cands=np.empty((_N_CANDIDATES, 4)),
        G=np.empty((3, 4, 4)), link=np.empty((4, 5, 2, 3)), sub=np.empty((4, 4, 2, 3)), W=np.empty(3))


@nb.njit(**_JIT)
def _outputs(n: int, n_rows: int) -> KernelOutput:
    """The kernels' outputs for n samples (`_samples` writes every sample's entries)."""
    return KernelOutput(rows=np.empty((n_rows, n)), in_contact=np.empty((4, n), np.bool_),
                        case=np.empty(n, np.uint8), status=np.empty(n, np.int8))


def evaluate_rows(inp: KernelInput, par: KernelParams) -> KernelOutput:
    """`RoverModel._evaluate` up to its output table, sample by sample: the input (KernelInput)
    for the rover and convention (KernelParams) -> KernelOutput (see the three structures)."""
    return KernelOutput(*_rows_serial(*inp, *par))


#: KernelInput's field count: `_rows_serial`'s first arguments.
_N_INPUT_FIELDS = len(KernelInput._fields)


@nb.njit(**_JIT)
def _rows_serial(*fields: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`evaluate_rows`' compiled body. It takes KernelInput's fields, then KernelParams', and
    returns KernelOutput's as a plain tuple: numba dispatches plain arguments and boxes a plain
    tuple about 3.5 us faster per call than two named tuples in and one out, and the node steps
    one sample per cycle. The structures are rebuilt here, at no cost."""
    inp = KernelInput(*fields[:_N_INPUT_FIELDS])
    par = KernelParams(*fields[_N_INPUT_FIELDS:])
    out = _outputs(inp.joint_position.shape[0], par.n_rows)
    _samples(0, inp.joint_position.shape[0], inp, par, out, _workspace())
    return out.rows, out.in_contact, out.case, out.status


#: Samples from which `RoverModel.evaluate` runs the parallel kernel (`evaluate_rows_parallel`)
#: instead of the serial one: below it the threads' start and join (tens of microseconds; the
#: first parallel call of a process also starts the thread pool) cost more than they save.
#: `RoverModel.step` (one sample) always runs the serial kernel.
PARALLEL_MIN_SAMPLES = 512


#: Chunks of the parallel kernel per thread, and the fewest samples in a chunk: the threads take
#: chunks as they finish the last one (numba's dynamic schedule, parallel chunk size 1), so a
#: thread slowed by other load on its CPU does not hold up the call.
_CHUNKS_PER_THREAD, _MIN_CHUNK = 8, 64


def evaluate_rows_parallel(inp: KernelInput, par: KernelParams) -> KernelOutput:
    """`evaluate_rows` (same arguments, same results bit for bit) on numba's threads: the samples
    in contiguous chunks (numba.prange; _CHUNKS_PER_THREAD per thread), each chunk through
    `_samples` with its own scratch arrays.

    Threads: numba's thread pool, numba.get_num_threads() of them: NUMBA_NUM_THREADS, by default
    the CPUs this process may run on (or fewer after numba.set_num_threads). The threading layer
    is numba's choice (NUMBA_THREADING_LAYER; OpenMP here, TBB being absent). Only this function
    starts the pool (at its first call); the serial kernel, and so `RoverModel.step`, never do.
    The kernel compiles at its first call, not at import, and is cached like the others (the
    chunk count is an argument: numba cannot cache a parallel kernel that asks for the thread
    count itself)."""
    n = inp.joint_position.shape[0]
    chunks = min(_CHUNKS_PER_THREAD * nb.get_num_threads(), -(-n // _MIN_CHUNK))
    previous = nb.set_parallel_chunksize(1)
    try:
        return _rows_parallel(inp, par, chunks)
    finally:
        nb.set_parallel_chunksize(previous)


def _rows_parallel(inp: KernelInput, par: KernelParams, chunks: int) -> KernelOutput:
    """`evaluate_rows_parallel`: the samples in `chunks` contiguous chunks. The outputs are
    allocated here, outside the parallel kernel (numba's parfor lowering cannot carry a named
    tuple built inside the parallel function into its loop body)."""
    out = _outputs(inp.joint_position.shape[0], par.n_rows)
    _chunks_parallel(inp, par, out, chunks)
    return out


@nb.njit(parallel=True, **_JIT)
def _chunks_parallel(inp: KernelInput, par: KernelParams, out: KernelOutput, chunks: int) -> None:
    """`_rows_parallel`'s loop: chunk k of `chunks` through `_samples` with its own Workspace."""
    n = inp.joint_position.shape[0]
    n_chunks = max(1, min(n, chunks))
    for k in nb.prange(n_chunks):
        lo, hi = k * n // n_chunks, (k + 1) * n // n_chunks
        _samples(lo, hi, inp, par, out, _workspace())
