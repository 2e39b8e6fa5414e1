"""Ground normal forces by contact case (thesis eqs 4.32-4.67, Inertial11 of Rne_base9.m).

Thesis frames and leg order (RF, RR, LF, LR in its labels). Traction and friction are
neglected (mu = 0) as in the thesis: the ground can push each wheel only along its surface
normal n_w, and the equations solved are those that tangential (traction) forces at the contact
points do not enter.

Two solvers, selected by the dynamics convention:

* `thesis`: the listing's case logic as printed: four legs with its symmetric reductions (roll != 0
  forces front = rear on each side, otherwise left = right), two legs of one side, three legs
  with one side's front or rear lifted, then its constraint handling (a non-positive force on an
  axle or a side re-solves that case; any other non-positive force is set to zero without
  solving again). Patterns the listing does not cover use the general solver.
* `physical` (general, beyond the thesis; its ch. 6 names it future work): the three balance
  equations of the support plane (normal nu = mean surface normal, centroid P of the contacts):
  force along nu, moments about the two in-plane axes through P. With four wheels the solutions
  form a line N0 + t v (N0 minimum-norm, v spanning the null space); the solver takes the
  minimum-norm point with N >= 0 (and N = 0 on wheels known to be off the ground). When no
  such point exists the rover is tipping about an edge: the two wheels of that edge carry the
  load with the thesis's edge equations (as for the critical moments), the edge chosen as the
  candidate that leaves the smallest imbalance. It always solves again after a loss of contact,
  so the forces satisfy the equations of the case it reports.
"""
from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

import numpy as np

from rover_stability.model import vec3
from rover_stability.model.frames import THESIS_LEG_FRONT, THESIS_LEG_SIDE, THESIS_TO_PHYSICAL, WHEELS


class ContactError(ValueError):
    """The contact geometry is degenerate (coincident contacts, crossed legs, no support plane)."""


class ContactCase(enum.IntEnum):
    """The contact case of a sample (the CASE_* constants of NormalForces.msg; tested equal)."""

    NONE = 0
    FOUR_SYMMETRIC = 1
    FOUR_GENERAL = 2
    THREE_LEGS = 3
    TWO_LEGS_SIDE = 4
    TWO_LEGS_OTHER = 5
    ONE_LEG = 6
    NO_CONTACT = 7


# Plain ints of the cases, for the tables and the compiled kernel.
(CASE_NONE, CASE_FOUR_SYMMETRIC, CASE_FOUR_GENERAL, CASE_THREE_LEGS, CASE_TWO_LEGS_SIDE, CASE_TWO_LEGS_OTHER,
 CASE_ONE_LEG, CASE_NO_CONTACT) = (int(case) for case in ContactCase)
CASE_NAMES: dict[int, str] = {int(case): case.name.lower() for case in ContactCase}

#: Edges in the thesis's terms, with their wheel pairs (thesis order) and the U axis index of the
#: moment component that splits the load between the two (1 = y_U longitudinal, 2 = z_U lateral).
#: Order: front, rear, thesis-right (its R wheels carry: tipping over the PHYSICAL left side),
#: thesis-left (tipping over the physical right side).
EDGE_PAIRS: np.ndarray = np.array([[0, 2], [1, 3], [0, 1], [2, 3]])
EDGE_SPLIT_AXIS: np.ndarray = np.array([1, 1, 2, 2])
#: Diagonal pairs (used only as tipping fallbacks).
DIAGONAL_PAIRS: np.ndarray = np.array([[0, 3], [1, 2]])

#: The listing's tolerance (|F| < TOL -> 0, |roll|, |pitch| < TOL -> 0).
THESIS_TOL = 1e-5


@dataclass(frozen=True)
class ContactGeometry:
    """Contact geometry and applied loads of N samples, thesis frames.

    p: (N, 4, 3) contact points in U (m); n: (N, 4, 3) unit surface normals;
    F: (N, 3) total applied force (N); M: (N, 3) total applied moment about the U origin (N*m).
    """

    p: np.ndarray
    n: np.ndarray
    F: np.ndarray
    M: np.ndarray

    def moments_about_contacts(self) -> np.ndarray:
        """Applied moment about each contact point (N, 4, 3): M - p_a x F (the thesis's M1..M4)."""
        return vec3.aos(self._soa().Mc)

    def unit_normal_moments(self) -> np.ndarray:
        """G[:, a, w] = (p_w - p_a) x n_w (N, 4, 4, 3): moment about contact a of a unit normal
        force at wheel w (the thesis's B, C, D, E vectors)."""
        return vec3.aos(self._soa().G)

    def _soa(self) -> _Geo:
        return _Geo(*(vec3.soa(np.asarray(x, float)) for x in (self.p, self.n, self.F, self.M)))


class _Geo:
    """A ContactGeometry in component-first, sample-last arrays: p, n (3, 4, N), F, M (3, N);
    derived quantities are computed once, on first use."""

    def __init__(self, p: np.ndarray, n: np.ndarray, F: np.ndarray, M: np.ndarray) -> None:
        self.p, self.n, self.F, self.M = p, n, F, M

    @property
    def size(self) -> int:
        return self.p.shape[-1]

    def subset(self, idx: np.ndarray) -> _Geo:
        """The samples idx (indices into the last axis)."""
        return _Geo(self.p[..., idx], self.n[..., idx], self.F[..., idx], self.M[..., idx])

    @functools.cached_property
    def Mc(self) -> np.ndarray:
        """Applied moment about each contact point, M - p_a x F (3, 4, N)."""
        return self.M[:, None] - vec3.cross(self.p, self.F[:, None])

    @functools.cached_property
    def G(self) -> np.ndarray:
        """G[:, a, w] = (p_w - p_a) x n_w (3, 4, 4, N)."""
        return vec3.cross(self.p[:, None] - self.p[:, :, None], self.n[:, None])

    @functools.cached_property
    def nu(self) -> np.ndarray:
        """Unit normal of the support plane, the normalised sum of the wheels' normals (3, N)."""
        nu = _sum4(self.n)
        norm = np.sqrt(vec3.dot(nu, nu))
        if (norm < 1e-9).any():
            raise ContactError("degenerate surface: the wheels' normals cancel (no support plane)")
        return nu / norm

    @functools.cached_property
    def balance(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`balance_equations`: A (3, 4, N), b (3, N), characteristic length (N,)."""
        nu = self.nu
        P = _sum4(self.p) / 4.0
        lat = _E_Z - nu[2] * nu
        lat_norm = np.sqrt(vec3.dot(lat, lat))
        if (lat_norm < 1e-9).any():
            raise ContactError("degenerate surface: the support plane is vertical")
        e_lat = lat / lat_norm
        # e_lon = e_lat x nu and the moment of F about the origin, P x F, in one call
        e_lon, PxF = vec3.cross(vec3.stack1([e_lat, P]), vec3.stack1([nu, self.F])).transpose(1, 0, 2)
        r = self.p - P[:, None]
        mom = vec3.cross(r, self.n)                                     # (3, 4, N)
        axes = vec3.stack1([nu, e_lon, e_lat])                          # (3 comps, 3 rows, N)
        A = vec3.dot(vec3.stack1([self.n, mom, mom]), axes[:, :, None])       # (3 rows, 4, N)
        M_P = self.M - PxF
        b = -vec3.dot(vec3.stack1([self.F, M_P, M_P]), axes)
        length = _sum4(np.sqrt(vec3.dot(r, r))[None])[0] / 4.0
        return A, b, length


#: The vertical z_U... (the support plane's lateral axis is z_U projected onto it): (3, 1).
_E_Z = np.array([0.0, 0.0, 1.0])[:, None]


def _sum4(x: np.ndarray) -> np.ndarray:
    """Sum over the four wheels (axis 1) in wheel order: (3, 4, ...) -> (3, ...)."""
    return np.add.reduce(x, axis=1)


@dataclass(frozen=True)
class ContactSolution:
    """normal_force: (N, 4) N >= 0; in_contact: (N, 4) bool; case: (N,) CASE_*;
    residual: (N, 3) residuals of the support-plane balance equations (N, N*m, N*m)."""

    normal_force: np.ndarray
    in_contact: np.ndarray
    case: np.ndarray
    residual: np.ndarray


def check_geometry(p: np.ndarray) -> None:
    """Raise ContactError unless front contacts lie ahead of rear ones and the thesis's R contacts
    lie on the +z_U side of its L contacts, with no two contacts coincident."""
    _check_geometry(vec3.soa(np.asarray(p, float)))


#: The six wheel pairs (a < b).
_PAIR_A, _PAIR_B = np.triu_indices(4, 1)


def _check_geometry(p: np.ndarray) -> None:
    """`check_geometry` for contact points (3, 4, N). Messages name the wheels physically."""
    d = p.take(_PAIR_A, axis=1) - p.take(_PAIR_B, axis=1)
    close = np.sqrt(vec3.dot(d, d)) < 1e-6
    if close.any():
        k = int(np.argmax(close.any(axis=-1)))
        raise ContactError(f"degenerate configuration: the {_wheel(_PAIR_A[k])} and {_wheel(_PAIR_B[k])} "
                           f"contact points coincide")
    y, z = p[1], p[2]
    for front, rear in ((0, 1), (2, 3)):
        if (y[front] <= y[rear]).any():
            raise ContactError(f"degenerate configuration: the {_wheel(front)} contact is not ahead of the "
                               f"{_wheel(rear)} contact (along x, REP 103)")
    if (np.minimum(z[0], z[1]) <= np.maximum(z[2], z[3])).any():
        raise ContactError("degenerate configuration: the left contacts (LF, LR) are not all left of the "
                           "right contacts (RF, RR) (along y, REP 103)")


def _wheel(thesis_leg: int) -> str:
    """Physical label (RF, RR, LF, LR) of a thesis leg index."""
    return WHEELS[int(THESIS_TO_PHYSICAL[thesis_leg])].upper()


def pair_forces(geo: ContactGeometry, pairs: np.ndarray, axes: np.ndarray | None) -> np.ndarray:
    """Normal forces when only the two wheels of each pair carry load (N, P, 4), clamped >= 0.

    For a pair (a, b): N_a = -(M_b . u) / (((p_a - p_b) x n_a) . u) and likewise N_b, the moment
    balance about the other wheel's contact along an axis u across the pair (eqs 5.1-5.11).
    `axes` gives a fixed U axis index per pair (the thesis's choice: y_U for axles, z_U for sides);
    None uses u = nu x (p_b - p_a) normalised, the in-plane axis perpendicular to the pair's line.
    """
    return _pair_forces(geo._soa(), pairs, axes).transpose(2, 0, 1)


@functools.cache
def _pair_layout(pairs: tuple[tuple[int, int], ...]) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """For pairs ((a, b), ...): wheels `this` = (a..., b...) and `other` = (b..., a...) (2P,),
    and the (pair, wheel) positions of the 2P results in the (P, 4, N) output."""
    pa = np.array(pairs)
    this = np.concatenate([pa[:, 0], pa[:, 1]])
    other = np.concatenate([pa[:, 1], pa[:, 0]])
    return this, other, (np.tile(np.arange(len(pa)), 2), this)


def _pair_forces(geo: _Geo, pairs: np.ndarray, axes: np.ndarray | None) -> np.ndarray:
    """`pair_forces` -> (P, 4, N). Both wheels of all pairs at once: wheel `this` balanced about
    the contact of `other` (the pair's other wheel)."""
    n_pairs = len(pairs)
    this, other, out_at = _pair_layout(tuple(map(tuple, np.asarray(pairs).tolist())))
    d = geo.p.take(this, axis=1) - geo.p.take(other, axis=1)           # p_this - p_other (3, 2P, N)
    G = vec3.cross(d, geo.n.take(this, axis=1))                       # (p_this - p_other) x n_this
    Mc = geo.Mc.take(other, axis=1)
    if axes is not None:
        ax = np.concatenate([axes, axes])
        den = G[ax, np.arange(2 * n_pairs)]                             # (2P, N)
        num = Mc[ax, np.arange(2 * n_pairs)]
    else:
        # u = nu x (p_b - p_a) = (p_a - p_b) x nu, normalised, for both wheels of the pair
        u = vec3.cross(d[:, :n_pairs], geo.nu[:, None])
        u = u / np.sqrt(vec3.dot(u, u))
        den = vec3.dot(G.reshape(3, 2, n_pairs, -1), u[:, None]).reshape(2 * n_pairs, -1)
        num = vec3.dot(Mc.reshape(3, 2, n_pairs, -1), u[:, None]).reshape(2 * n_pairs, -1)
    small = np.abs(den) < 1e-12
    if small.any():
        k = int(np.argmax(small.any(axis=-1).reshape(2, n_pairs).any(axis=0)))
        raise ContactError(f"degenerate configuration: the {_wheel(pairs[k][0])} and {_wheel(pairs[k][1])} "
                           f"contacts give no lever arm")
    out = np.zeros((n_pairs, 4, geo.size))
    out[out_at] = np.maximum(-num / den, 0.0)
    return out


def balance_equations(geo: ContactGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The support plane's balance equations A N = b: A (N, 3, 4), b (N, 3), and the
    characteristic length (N,) used to weigh moment residuals against force residuals.

    Force along nu, moments about the plane's longitudinal and lateral axes through the
    contacts' centroid P (e_lat = z_U projected onto the plane, e_lon = e_lat x nu)."""
    A, b, length = geo._soa().balance
    return A.transpose(2, 0, 1), b.T, length


def _residual(A: np.ndarray, b: np.ndarray, N: np.ndarray) -> np.ndarray:
    """A N - b for A (3, 4, ...), N (4, ...), b (3, ...) -> (3, ...) (sum in wheel order)."""
    return _sum4(A * N[None]) - b


def _weighted_residual(A: np.ndarray, b: np.ndarray, N: np.ndarray, length: np.ndarray) -> np.ndarray:
    """|force residual| + (|moment residuals|) / length (...) for A (3, 4, ...), N (4, ...)."""
    r = np.abs(_residual(A, b, N))
    return r[0] + (r[1] + r[2]) / length


def _case_table() -> np.ndarray:
    """Contact case by in-contact pattern (bit w set: wheel w carries load) and by whether the
    four forces are symmetric (equal in front/rear or left/right pairs): (16, 2) uint8."""
    table = np.empty((16, 2), dtype=np.uint8)
    for code in range(16):
        pos = [bool(code >> w & 1) for w in range(4)]
        cnt = sum(pos)
        side_pair = pos == [True, True, False, False] or pos == [False, False, True, True]
        case = {4: CASE_FOUR_GENERAL, 3: CASE_THREE_LEGS, 1: CASE_ONE_LEG, 0: CASE_NO_CONTACT}.get(
            cnt, CASE_TWO_LEGS_SIDE if side_pair else CASE_TWO_LEGS_OTHER)
        table[code] = case
        if cnt == 4:
            table[code, 1] = CASE_FOUR_SYMMETRIC
    return table


_CASE_TABLE = _case_table()
#: Bit of each wheel in the pattern code (4, 1); wheels compared for symmetry: (0, 2), (1, 3)
#: (left = right on each axle) and (0, 1), (2, 3) (front = rear on each side).
_WHEEL_BIT = np.array([1, 2, 4, 8])[:, None]
_SYM_A, _SYM_B = np.array([0, 1, 0, 2]), np.array([2, 3, 1, 3])


def _classify(N: np.ndarray, solved_four: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Contact case (N,) uint8 and in-contact flags (4, N) for normal forces N (4, N)."""
    pos = N > 0.0
    code = np.add.reduce(pos * _WHEEL_BIT, axis=0)
    eq = np.abs(N.take(_SYM_A, axis=0) - N.take(_SYM_B, axis=0)) <= 1e-9 * scale
    sym = (eq[0] & eq[1]) | (eq[2] & eq[3])
    return _CASE_TABLE[code, sym.view(np.uint8)], pos


def solve_general(geo: ContactGeometry, allowed: np.ndarray,
                  edge_forces: np.ndarray | None = None) -> ContactSolution:
    """The `physical` solver (see the module docstring). allowed: (N, 4) bool, False where a wheel
    is known to be off the ground. edge_forces: (N, 4, 4) pair solutions for EDGE_PAIRS with
    u = nu x edge (computed if None)."""
    ef = None if edge_forces is None else np.asarray(edge_forces).transpose(1, 2, 0)
    return _solution(*_solve_general(geo._soa(), np.asarray(allowed, bool).T, ef))


def _solution(N: np.ndarray, pos: np.ndarray, case: np.ndarray, residual: np.ndarray) -> ContactSolution:
    return ContactSolution(normal_force=N.T, in_contact=pos.T, case=case, residual=residual.T)


def _det3(c0: np.ndarray, c1: np.ndarray, c2: np.ndarray) -> np.ndarray:
    """Determinant of the 3 x 3 matrices with columns c0, c1, c2 (3, ...): c0 . (c1 x c2)."""
    return vec3.dot(c0, vec3.cross(c1, c2))


#: Columns kept for the null vector's minors (column i deleted) and their signs (-1)^i.
_MINOR_COLUMNS = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
_MINOR_SIGN = np.array([1.0, -1.0, 1.0, -1.0])[:, None]


def _solve_general(geo: _Geo, allowed: np.ndarray, edge_forces: np.ndarray | None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`solve_general` with allowed (4, N) and edge_forces (4 edges, 4, N) -> normal forces
    (4, N), in-contact flags (4, N), case (N,), residual (3, N)."""
    A, b, length = geo.balance
    # minimum-norm solution N0 = A^T (A A^T)^-1 b; with M = A A^T (symmetric, rows m_i):
    # M^-1 = [m1 x m2, m2 x m0, m0 x m1] / det(M)
    AAt = np.add.reduce(A[:, None] * A[None], axis=2)                    # (3, 3, N)
    adj = vec3.cross(AAt.take(_ROLL1, axis=1), AAt.take(_ROLL2, axis=1))  # adj[:, i] = m_{i+1} x m_{i+2}
    det = vec3.dot(AAt[:, 0], adj[:, 0])
    if (np.abs(det) < 1e-18).any():
        raise ContactError("degenerate configuration: the contacts do not span a support polygon")
    N0 = vec3.dot(A, (vec3.matvec(adj, b) / det)[:, None])               # (4, N)
    # null vector of A (3 x 4): signed 3 x 3 minors
    cols = A.take(_MINOR_COLUMNS, axis=1)                                 # (3, 4, 3, N)
    v = _MINOR_SIGN * _det3(cols[:, :, 0], cols[:, :, 1], cols[:, :, 2])
    v /= np.sqrt(_sum4((v * v)[None])[0])
    scale = np.maximum(np.abs(b[0]), 1e-12)
    tol = 1e-12 * scale
    # N = N0 + t v >= 0 on the allowed wheels: lo <= t <= hi; t = the feasible t nearest 0
    vpos = v > 1e-12
    vneg = v < -1e-12
    vzero = ~(vpos | vneg)
    ratio = np.divide(-N0, v, out=np.zeros_like(v), where=~vzero)       # used only where v != 0
    every = allowed.all()
    if not every:
        vpos, vneg = allowed & vpos, allowed & vneg
    lo = np.where(vpos, ratio, -np.inf).max(axis=0)
    hi = np.where(vneg, ratio, np.inf).min(axis=0)
    t = np.minimum(np.maximum(0.0, lo), hi)                               # np.clip(0, lo, hi)
    if every:
        feasible = (lo <= hi + 1e-9 * np.maximum(np.abs(t), 1.0)) & ~(vzero & (N0 < -tol)).any(axis=0)
    else:
        off = ~allowed
        n_off = off.sum(axis=0)
        bad_zero = (allowed & vzero & (N0 < -tol)).any(axis=0)
        # one wheel known off: t is fixed by N_off = 0
        off_idx = np.argmax(off, axis=0)
        rows = np.arange(geo.size)
        off_zero = vzero[off_idx, rows]
        off_ok = ~off_zero | (np.abs(N0[off_idx, rows]) <= tol)
        t = np.where((n_off == 1) & ~off_zero, ratio[off_idx, rows], t)
        eps = 1e-9 * np.maximum(np.abs(t), 1.0)
        feasible = ((lo <= hi + eps) & ~bad_zero
                    & ((n_off == 0) | ((n_off == 1) & off_ok & (t >= lo - eps) & (t <= hi + eps))))
    N = N0 + t * v
    N = np.maximum(N, 0.0) if every else np.where(allowed, np.maximum(N, 0.0), 0.0)
    N[N <= tol] = 0.0
    if not feasible.all():
        N = _tipping(geo, allowed, edge_forces, feasible, N)
    case, pos = _classify(N, feasible, scale)
    return N, pos, case, _residual(A, b, N)


#: Tipping candidates: the four edges, the two diagonals, the four single wheels.
_CANDIDATE_WHEELS = [tuple(p) for p in EDGE_PAIRS] + [tuple(p) for p in DIAGONAL_PAIRS] + [(w,) for w in range(4)]
_CANDIDATE_USES = np.array([[w in c for w in range(4)] for c in _CANDIDATE_WHEELS])   # (10, 4)


def _tipping(geo: _Geo, allowed: np.ndarray, edge_forces: np.ndarray | None, feasible: np.ndarray,
             N: np.ndarray) -> np.ndarray:
    """Normal forces (4, N) with the infeasible samples replaced by the allowed tipping candidate
    (edge pair, diagonal or single wheel) that leaves the smallest weighted imbalance. The
    candidates are computed for those samples only."""
    idx = np.flatnonzero(~feasible)
    sub = geo.subset(idx)
    edges = _pair_forces(sub, EDGE_PAIRS, None) if edge_forces is None else edge_forces[..., idx]
    diag = _pair_forces(sub, DIAGONAL_PAIRS, None)
    A, b, length = sub.balance
    nu = sub.nu
    single = np.zeros((4, 4, len(idx)))
    single[np.arange(4), np.arange(4)] = np.maximum(-vec3.dot(sub.F, nu)[None] / vec3.dot(sub.n, nu[:, None]), 0.0)
    cands = np.concatenate([edges, diag, single])                        # (10, 4, n)
    usable = ~np.any(_CANDIDATE_USES[:, :, None] & ~allowed[None, :, idx], axis=1)   # (10, n)
    res = _weighted_residual(A[:, :, None], b[:, None], cands.transpose(1, 0, 2), length)  # (10, n)
    res = np.where(usable, res, np.inf)
    best = np.argmin(res, axis=0)
    cols = np.arange(len(idx))
    fb = cands[best, :, cols].T                                            # (4, n)
    fb = np.where(np.isfinite(res[best, cols]), fb, 0.0)
    N = N.copy()
    N[:, idx] = fb
    return N


_ROLL1, _ROLL2 = vec3._ROLL1, vec3._ROLL2
def solve_thesis(geo: ContactGeometry, allowed: np.ndarray, roll: np.ndarray, pitch: np.ndarray) -> ContactSolution:
    """The listing's case logic (Inertial11), vectorised over samples. roll, pitch: (N,) rad."""
    return _solution(*_solve_thesis(geo._soa(), np.asarray(allowed, bool).T, np.asarray(roll), np.asarray(pitch)))


def _solve_thesis(geo: _Geo, allowed: np.ndarray, roll: np.ndarray, pitch: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`solve_thesis` with allowed (4, N) -> normal forces (4, N), in-contact flags (4, N),
    case (N,), residual (3, N). Mc[k, a] is M_a's component k (M1..M4 = Mc[:, 0..3]); the
    thesis's B, C, D, E vectors are G[:, 0..3] (only wheels allowed to touch)."""
    Mc = geo.Mc
    G = geo.G * allowed                                          # (3, 4, 4, N) * (4 w, N)
    H = geo.n[0]                                                 # x_U components of the normals
    Fx = geo.F[0]
    n_samples = geo.size
    zero = np.zeros(n_samples)
    N = np.full((4, n_samples), np.nan)
    tR, tRR, tLF, tLR = allowed
    all4 = tR & tRR & tLF & tLR
    roll_nz = np.abs(roll) >= THESIS_TOL
    pitch_nz = np.abs(pitch) >= THESIS_TOL
    with np.errstate(divide="ignore", invalid="ignore"):
        # four legs, roll != 0 and pitch == 0: front = rear on each side (y_U moments)
        a_rf = -Mc[1, 2] / (G[1, 2, 0] + G[1, 2, 1])
        a_lf = -Mc[1, 0] / (G[1, 0, 2] + G[1, 0, 3])
        x1 = np.array([a_rf, a_rf, a_lf, a_lf])
        # four legs, roll == 0: left = right (z_U moments)
        b_rf = -Mc[2, 1] / (G[2, 1, 0] + G[2, 1, 2])
        b_rr = -Mc[2, 0] / (G[2, 0, 1] + G[2, 0, 3])
        x2 = np.array([b_rf, b_rr, b_rf, b_rr])
        # right legs only / left legs only (2 x 2)
        x_r = np.array([-Mc[2, 1] / G[2, 1, 0], -Mc[2, 0] / G[2, 0, 1], zero, zero])
        x_l = np.array([zero, zero, -Mc[2, 3] / G[2, 3, 2], -Mc[2, 2] / G[2, 2, 3]])
    # three legs: right both + one left, and one right + left both (4 x 4)
    r3a = tR & tRR & (tLF ^ tLR)
    r3b = (tR ^ tRR) & tLF & tLR
    x3a = _three_legs(G, Mc, H, Fx, (0, 0, 1), r3a)
    x3b = _three_legs(G, Mc, H, Fx, (2, 2, 3), r3b)
    N = np.where(all4 & roll_nz & ~pitch_nz, x1, N)
    N = np.where(all4 & ~roll_nz, x2, N)
    N = np.where(tR & tRR & ~tLF & ~tLR, x_r, N)
    N = np.where(~tR & ~tRR & tLF & tLR, x_l, N)
    N = np.where(r3a, x3a, N)
    N = np.where(r3b, x3b, N)
    covered = ~np.isnan(N).any(axis=0) & np.isfinite(N).all(axis=0)
    # tolerance
    N = np.where(np.abs(N) < THESIS_TOL, 0.0, N)
    # constraints: positive normal forces (the listing's if/elseif chain, then clamping)
    with np.errstate(divide="ignore", invalid="ignore"):
        c_front = np.array([-Mc[1, 2] / G[1, 2, 0], N[1], -Mc[1, 0] / G[1, 0, 2], N[3]])
        c_rear = np.array([N[0], -Mc[1, 3] / G[1, 3, 1], N[2], -Mc[1, 1] / G[1, 1, 3]])
        c_left = np.array([N[0], N[1], -Mc[2, 3] / G[2, 3, 2], -Mc[2, 2] / G[2, 2, 3]])
        c_right = np.array([-Mc[2, 1] / G[2, 1, 0], -Mc[2, 0] / G[2, 0, 1], N[2], N[3]])
    rear_out = (N[1] <= 0) & (N[3] <= 0)
    front_out = ~rear_out & (N[0] <= 0) & (N[2] <= 0)
    right_out = ~rear_out & ~front_out & (N[0] <= 0) & (N[1] <= 0)
    left_out = ~rear_out & ~front_out & ~right_out & (N[2] <= 0) & (N[3] <= 0)
    N = np.where(rear_out, c_front, N)
    N = np.where(front_out, c_rear, N)
    N = np.where(right_out, c_left, N)
    N = np.where(left_out, c_right, N)
    N = np.where(rear_out & _WHEELS_REAR, 0.0, N)
    N = np.where(front_out & _WHEELS_FRONT, 0.0, N)
    N = np.where(right_out & _WHEELS_RIGHT, 0.0, N)
    N = np.where(left_out & _WHEELS_LEFT, 0.0, N)
    ok = covered & np.isfinite(N).all(axis=0)
    N = np.where(np.isfinite(N), np.maximum(N, 0.0), 0.0)
    A, b, _ = geo.balance
    if not ok.all():
        # patterns the listing does not cover (and degenerate 0/0 branches): the general solver
        idx = np.flatnonzero(~ok)
        N[:, idx] = _solve_general(geo.subset(idx), allowed[:, idx], None)[0]
    case, pos = _classify(N, ok, np.maximum(np.abs(b[0]), 1e-12))
    return N, pos, case, _residual(A, b, N)


#: Wheel masks (4, 1) of the rear, front, thesis-right and thesis-left wheels.
_WHEELS_REAR = ~THESIS_LEG_FRONT[:, None]
_WHEELS_FRONT = ~_WHEELS_REAR
_WHEELS_RIGHT = (THESIS_LEG_SIDE == 0)[:, None]
_WHEELS_LEFT = ~_WHEELS_RIGHT


def _three_legs(G: np.ndarray, Mc: np.ndarray, H: np.ndarray, Fx: np.ndarray, about: tuple[int, int, int],
                mask: np.ndarray) -> np.ndarray:
    """The listing's three-leg case (4 x 4): y_U moments about contact about[0], z_U moments
    about contacts about[1] and about[2], and the x_U force balance, solved where mask (N,);
    NaN elsewhere. Returns (4, N)."""
    if not np.any(mask):
        return np.full((4, mask.shape[0]), np.nan)
    a, b, c = about
    K = np.stack([G[1, a], G[2, b], G[2, c], H]).transpose(2, 0, 1)          # (N, 4 rows, 4 wheels)
    rhs = -np.stack([Mc[1, a], Mc[2, b], Mc[2, c], Fx], axis=1)             # (N, 4)
    return _safe_solve(K, rhs, mask).T


def _safe_solve(K: np.ndarray, b: np.ndarray, mask: np.ndarray) -> np.ndarray:
    out = np.full(b.shape, np.nan)
    if np.any(mask):
        Km, bm = K[mask], b[mask]
        good = np.abs(np.linalg.det(Km)) > 1e-15
        sol = np.full(bm.shape, np.nan)
        if np.any(good):
            sol[good] = np.linalg.solve(Km[good], bm[good][..., None])[..., 0]
        out[mask] = sol
    return out
