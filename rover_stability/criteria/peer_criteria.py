"""Peer stability criteria next to the thesis margin, and a time-to-tip predictor (pure numpy).

Everything here works on a :class:`~rover_stability.model.rover_model.ModelOutput` (or any object with the
same fields, see :class:`CriteriaInput`): REP 103 axes (x forward, y left, z up) in the
gravity-aligned frame at the platform centre, physical wheel order RF, RR, LF, LR, edge order
FRONT, REAR, LEFT, RIGHT (``frames.EDGES``), vectorised over N samples. Sign convention of every
criterion, as for the thesis margins: positive = stable, zero = tipping about that edge,
negative = past it.

Support polygon and edges
-------------------------
The edges pair the wheels as contact.py does (front = RF + LF, rear = RR + LR, left = LF + LR,
right = RF + RR). Each edge is the tip-over axis through its two contact points, directed
CLOCKWISE seen from above (LF -> RF, RR -> LR, LR -> LF, RF -> RR; the numbering of Papadopoulos
& Rey), so that with the right-hand rule a positive moment about the axis presses the other
wheels onto the ground (restoring). The polygon is the model's support polygon
(model/support.py, the one computation the thesis-margin path uses too): the convex hull of the
supporting wheels' contacts seen along the support normal. A supporting wheel inside the hull of
the others (a non-convex footprint, e.g. large conjunctional angles) is left out like a lifted
wheel: the named edges that used it report the hull's side across it.

Which wheels span the polygon is the ``support`` argument, (N, 4) bool, default all four. Pass
the wheels that are not known to be off the ground (:func:`support_from_hint`:
``contact_hint != HINT_NO_CONTACT``). It deliberately is NOT ``ModelOutput.in_contact``: a wheel
whose normal force has dropped to zero while it still stands on the ground is the tip-over the
criteria are meant to foresee; shrinking the polygon then would let the geometric criteria "see"
a tip only through the model's own force solution. With a wheel out of the support set the
polygon is the triangle of the other three: each named edge that used the missing wheel is
replaced by the triangle's side across the gap (walking the clockwise cycle from the missing
wheel to the next supporting one), so both of its named edges report the same diagonal (e.g.
LR off: REAR and LEFT are both the axis RR -> LF). With two supporting wheels the polygon is a
segment with no inside: every edge reports minus the absolute value about that segment (a
two-point support is never statically stable, cf. the thesis's bicycle, sec. 1.2.1). With fewer
than two the criteria are undefined: NaN.

Criteria (per edge e with axis through p_a -> p_b, unit direction a; c the centre of mass;
F, M_o the applied force and its moment about the platform centre, i.e. the links' weights and
inertial (d'Alembert) loads, everything but the ground; W the weight)
-------------------------------------------------------------------------------------------
* Static stability margin (McGhee & Frank 1968, "On the stability properties of quadruped
  creeping gaits", Math. Biosci. 3): the horizontal distance (m) from the vertical projection of
  c to the horizontal projection of the edge line, positive inside the polygon. Geometry only:
  no inertial load enters.
* Normalised energy stability margin (Hirose, Tsukagoshi & Yoneda 1998, "Normalized energy
  stability margin: generalized stability criterion for walking vehicles", CLAWAR'98; the energy
  margin of Messuri & Klein 1985 divided by the weight; formula as in Garcia & Gonzalez de
  Santos 2005, Robotica 23): the height (m) c must rise when the rover rotates about the edge
  line until c lies in the vertical plane through the edge:
  ``h = |r| cos(psi) - r_z`` with r the perpendicular from the edge line to c and
  psi the edge's inclination (cos psi = sqrt(1 - a_z^2)), i.e. |r| (1 - cos theta) cos psi.
  h >= 0 by construction; it is given the sign of the static margin (negative once c is past the
  vertical plane of the edge), so it is zero exactly where the static margin is zero.
* Dynamic stability margin (Lin & Song 1993, "Dynamic modeling, stability and energy efficiency
  of a quadrupedal walking machine", ICRA 1993; journal version J. Robotic Systems 18, 2001):
  per edge, the moment (about the directed edge line) of the applied load, F and M_o moved to
  the edge, ``(M_o - p_a x F) . a``, divided by W (m); the paper's margin is the smallest over
  the edges (the ``_min``). For a rover at rest on level ground this is W times
  the horizontal distance of c to the edge, so it equals the static margin (for an inclined edge,
  static margin times cos psi); it is also the moment the ground's normal forces must supply
  about the edge, which is what the thesis's margin measures (equal for a level four-wheel
  support; the thesis takes fixed lateral/longitudinal axes and builds its margin from the
  model's normal forces, which are zero once the lifting wheels are unloaded, while this comes
  from the applied load alone and goes negative past the tip).
* Force-Angle stability measure (Papadopoulos & Rey 1996, "A new measure of tipover stability
  margin for mobile manipulators", ICRA 1996, pp. 3111-3116): per tip-over axis,
  ``l = (I - a a^T)(p_b - c)`` the axis normal through c; ``f = (I - a a^T) F`` the net force's
  part normal to the axis; ``n = (a a^T) n_c`` with ``n_c = M_o - c x F`` the net moment about
  c; the couple's equivalent force pair ``f_n = (l^ x n) / |l|``; the effective force
  ``f* = f + f_n``; the angle ``theta = sigma arccos(f*^ . l^)`` with sigma = +1 when f* has a
  restoring moment about the directed axis (``(f* x l) . a > 0``), else -1 (computed as the
  signed angle atan2((f* x l^) . a, f* . l^), in (-pi, pi]; 0 when f* = 0); the measure
  ``beta = theta |F|`` (N; the angle in rad times the net force magnitude; 1996 form, without the
  distance factor of the 2000 journal version). f* has the same moment about the axis as the
  applied load, so beta has the sign of the dynamic margin and is zero exactly when it is
  (theta = 0: f* points at the axis). At rest (|F| = W) beta / W is the angle (rad) the net
  force can still turn before it points at the axis; near zero sin theta = W DSM / (|f*| |l|),
  so beta ~ W DSM / |l|.

Minima over the edges are (N,) arrays (NaN where the edges are undefined).

Time to tip
-----------
:class:`TimeToTip` (causal, stateful like stability.LevelMonitor; :meth:`TimeToTip.run` for a
series) predicts the time until a driving margin (default use: the thesis's
``margin_min_per_weight``) reaches zero: a least-squares polynomial (order 1 or 2) in
tau = t_i - t over the samples of the last ``window`` seconds, the earliest root tau > 0 of the
fitted polynomial; 0 when the current margin (measured, or the fit's value now) is <= 0; +inf
when no root is predicted (margin not decreasing, or the root beyond ``horizon``) or when fewer
than ``min_samples`` samples are in the window. :func:`warn_early` is the WARN-early rule
(time_to_tip < threshold).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rover_stability.criteria import time_to_tip_kernel as ttk
from rover_stability.model import support as sp
from rover_stability.model.attitude import HINT_NO_CONTACT
from rover_stability.model.frames import WHEELS

#: Physical wheel indices in frames.WHEELS order (rf, rr, lf, lr).
RF, RR, LF, LR = (WHEELS.index(w) for w in ("rf", "rr", "lf", "lr"))
#: The support quadrilateral's wheels in clockwise order seen from above (z up).
CLOCKWISE: np.ndarray = np.array([LF, RF, RR, LR])
#: Each edge's wheels (start, end), directed clockwise seen from above: FRONT LF -> RF,
#: REAR RR -> LR, LEFT LR -> LF, RIGHT RF -> RR.
EDGE_WHEELS: np.ndarray = np.array([[LF, RF], [RR, LR], [LR, LF], [RF, RR]])

_EPS = 1e-12


class CriteriaInput(Protocol):
    """The fields of ModelOutput the criteria read (a lightweight stand-in works too).

    contact_points: (N, 4, 3) m; centre_of_mass: (N, 3) m; applied_force: (N, 3) N;
    applied_moment: (N, 3) N*m about the platform centre; weight: N (float).
    """

    contact_points: np.ndarray
    centre_of_mass: np.ndarray
    applied_force: np.ndarray
    applied_moment: np.ndarray
    weight: float


@dataclass
class CriteriaOutput:
    """Peer criteria of N samples, edges FRONT, REAR, LEFT, RIGHT; positive = stable.

    force_angle: (N, 4) Force-Angle measure beta (N); force_angle_angle: (N, 4) its angle theta
      (rad); static_margin: (N, 4) m; energy_margin: (N, 4) m; dynamic_margin: (N, 4) m;
    *_min: (N,) minima over the edges (same units);
    edge_wheels: (N, 4, 2) int, the (start, end) wheels of each edge's axis actually used;
    support: (N, 4) bool, the wheels spanning the support polygon.
    NaN where fewer than two wheels support the rover.
    """

    force_angle: np.ndarray
    force_angle_angle: np.ndarray
    static_margin: np.ndarray
    energy_margin: np.ndarray
    dynamic_margin: np.ndarray
    force_angle_min: np.ndarray
    static_margin_min: np.ndarray
    energy_margin_min: np.ndarray
    dynamic_margin_min: np.ndarray
    edge_wheels: np.ndarray
    support: np.ndarray

    def __len__(self) -> int:
        return int(self.static_margin.shape[0])


def support_from_hint(contact_hint: np.ndarray) -> np.ndarray:
    """(N, 4) bool support set from ModelInput.contact_hint: every wheel not known to be off."""
    return np.asarray(contact_hint) != HINT_NO_CONTACT


def edge_wheels(support: np.ndarray) -> np.ndarray:
    """(N, 4, 2) start/end wheel of each edge's axis for a support set (N, 4) bool.

    A start wheel out of the support set is replaced by the previous supporting wheel of the
    clockwise cycle, an end wheel by the next one (so the triangle's side spans the gap). Rows
    with fewer than two supporting wheels get -1.
    """
    support = np.asarray(support, dtype=bool)
    n = support.shape[0]
    pos = np.empty(4, dtype=int)
    pos[CLOCKWISE] = np.arange(4)                       # cycle position of each wheel
    sup_cycle = support[:, CLOCKWISE]                   # (N, 4) support in cycle order
    out = np.full((n, 4, 2), -1, dtype=int)
    for e, (s, t) in enumerate(EDGE_WHEELS):
        back = (pos[s] - np.arange(4)) % 4              # s, its predecessor, ...
        fwd = (pos[t] + np.arange(4)) % 4               # t, its successor, ...
        ks = back[np.argmax(sup_cycle[:, back], axis=1)]
        kt = fwd[np.argmax(sup_cycle[:, fwd], axis=1)]
        out[:, e, 0] = CLOCKWISE[ks]
        out[:, e, 1] = CLOCKWISE[kt]
    out[support.sum(axis=1) < 2] = -1
    return out


_PAIR_LIST: list[tuple[int, int]] = [(int(a), int(b)) for a, b in sp.PAIRS]


def hull_wheels(out: CriteriaInput, support: np.ndarray) -> np.ndarray:
    """(N, 4) bool: the supporting wheels that are vertices of the support polygon
    (support.hull_wheels). A ModelOutput computed with the same support set carries its polygon
    (edge_margin's edges): taken from there; otherwise computed from the contact points and
    surface normals (vertical normals when `out` has none)."""
    em = getattr(out, "edge_margin", None)
    own = getattr(out, "support", None)
    if em is not None and own is not None and support.shape[0] == 1 and own.shape == support.shape:
        if own[0].tolist() == support[0].tolist():
            present = [m == m for m in em[0].tolist()]               # not NaN
            wheels = [False] * 4
            for (a, b), p in zip(_PAIR_LIST, present):
                if p:
                    wheels[a] = wheels[b] = True
            return np.array([wheels])
    if em is not None and own is not None and np.array_equal(own, support):
        is_edge = ~np.isnan(np.asarray(em))
        hull = np.zeros(support.shape, bool)
        for k, (a, b) in enumerate(sp.PAIRS.tolist()):
            hull[:, a] |= is_edge[:, k]
            hull[:, b] |= is_edge[:, k]
        return hull
    P = np.asarray(out.contact_points, dtype=float)
    normals = getattr(out, "surface_normals", None)
    if normals is None:
        normals = np.broadcast_to(np.array([0.0, 0.0, 1.0]), P.shape)
    return sp.hull_wheels(P, normals, support)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def criteria(out: CriteriaInput, support: np.ndarray | None = None) -> CriteriaOutput:
    """The four peer criteria per edge for N samples (see the module docstring for the formulas).

    out: a ModelOutput (or a CriteriaInput). support: (N, 4) bool wheels spanning the support
    polygon (default all four; pass support_from_hint(inp.contact_hint) for the wheels known to
    be on the ground).
    """
    P = np.asarray(out.contact_points, dtype=float)            # (N, 4, 3)
    c = np.asarray(out.centre_of_mass, dtype=float)            # (N, 3)
    F = np.asarray(out.applied_force, dtype=float)             # (N, 3)
    Mo = np.asarray(out.applied_moment, dtype=float)           # (N, 3)
    W = float(out.weight)
    n = P.shape[0]
    if P.shape != (n, 4, 3) or c.shape != (n, 3) or F.shape != (n, 3) or Mo.shape != (n, 3):
        raise ValueError("criteria: expected contact_points (N, 4, 3) and centre_of_mass, "
                         "applied_force, applied_moment (N, 3)")
    if not (np.isfinite(W) and W > 0):
        raise ValueError(f"criteria: the weight must be positive, got {W!r}")
    if support is None:
        support = np.ones((n, 4), dtype=bool)
    support = np.asarray(support, dtype=bool)
    if support.shape != (n, 4):
        raise ValueError(f"criteria: support must have shape ({n}, 4), got {support.shape}")
    hull = hull_wheels(out, support)
    if n == 1:
        return _criteria_one(P[0], c[0], F[0], Mo[0], W, support, hull)
    ew = edge_wheels(hull)                                     # (N, 4, 2)
    defined = ew[:, 0, 0] >= 0
    idx = np.where(ew >= 0, ew, 0)
    rows = np.arange(n)[:, None]
    pa = P[rows, idx[:, :, 0]]                                 # (N, 4, 3)
    pb = P[rows, idx[:, :, 1]]
    cc = c[:, None, :]
    FF = np.broadcast_to(F[:, None, :], pa.shape)
    d = pb - pa
    d[~defined] = (1.0, 0.0, 0.0)                              # placeholders, NaN at the end
    a = d / np.linalg.norm(d, axis=-1, keepdims=True)          # unit axes, clockwise

    # static stability margin: horizontal signed distance, interior on the right of the
    # clockwise edge -> ssm = -(e_h x r_h)_z / |e_h|
    dh = d[..., :2]
    rh = (cc - pa)[..., :2]
    len_h = np.linalg.norm(dh, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ssm = -(dh[..., 0] * rh[..., 1] - dh[..., 1] * rh[..., 0]) / len_h

    # normalised energy stability margin
    r = (cc - pa) - _dot(cc - pa, a)[..., None] * a             # perpendicular edge line -> c
    cos_psi = np.sqrt(np.clip(1.0 - a[..., 2] ** 2, 0.0, 1.0))
    h = np.maximum(np.linalg.norm(r, axis=-1) * cos_psi - r[..., 2], 0.0)
    nesm = np.where(ssm < 0, -h, h)

    # dynamic stability margin: moment of the applied load about the directed edge line
    m_edge = _dot(Mo[:, None, :] - np.cross(pa, FF), a)
    dsm = m_edge / W

    # force-angle stability measure
    nc = Mo - np.cross(c, F)                                   # net moment about c
    l_vec = (pb - cc) - _dot(pb - cc, a)[..., None] * a
    l_len = np.linalg.norm(l_vec, axis=-1)
    l_hat = l_vec / np.maximum(l_len, _EPS)[..., None]
    f_perp = FF - _dot(FF, a)[..., None] * a
    n_ax = _dot(nc[:, None, :], a)[..., None] * a
    f_n = np.cross(l_hat, n_ax) / np.maximum(l_len, _EPS)[..., None]
    f_star = f_perp + f_n
    fs_len = np.linalg.norm(f_star, axis=-1)
    # f* and l are both normal to the axis: the signed angle from l to f* about the axis,
    # sigma * arccos(f*^ . l^), computed as atan2 (accurate near 0)
    theta = np.arctan2(_dot(np.cross(f_star, l_hat), a), _dot(f_star, l_hat))
    theta = np.where(fs_len > _EPS * max(W, 1.0), theta, 0.0)
    fasm = theta * np.linalg.norm(F, axis=-1)[:, None]

    # two supporting wheels: a segment has no inside
    two = hull.sum(axis=1) == 2
    vals = []
    for v in (fasm, theta, ssm, nesm, dsm):
        v = np.where(two[:, None], -np.abs(v), v)
        v = np.where(defined[:, None], v, np.nan)
        vals.append(v)
    fasm, theta, ssm, nesm, dsm = vals
    return CriteriaOutput(
        force_angle=fasm, force_angle_angle=theta, static_margin=ssm, energy_margin=nesm,
        dynamic_margin=dsm,
        force_angle_min=fasm.min(axis=1), static_margin_min=ssm.min(axis=1),
        energy_margin_min=nesm.min(axis=1), dynamic_margin_min=dsm.min(axis=1),
        edge_wheels=ew, support=support,
    )


# --- one sample: the same formulas in scalar float arithmetic ----------------------------------
# A cycle of the node evaluates one sample; numpy's per-call overhead on (1, 4, 3) arrays costs
# ~300 us there, scalar floats ~40 us. Every operation below is the one of the vectorised code in
# the same order (elementwise IEEE arithmetic, sums left to right, numpy's cross product formula),
# and the angle goes through np.arctan2 on the same 4 values, so both give identical bits
# (test_criteria checks it on every thesis scenario).

Vec = tuple[float, float, float]


def _sub(u: Vec, v: Vec) -> Vec:
    return (u[0] - v[0], u[1] - v[1], u[2] - v[2])


def _dot3(u: Vec, v: Vec) -> float:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _cross3(u: Vec, v: Vec) -> Vec:
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _scale(u: Vec, k: float) -> Vec:
    return (u[0] * k, u[1] * k, u[2] * k)


def _reject(u: Vec, a: Vec) -> Vec:
    """u - (u . a) a (the part of u normal to the unit axis a)."""
    k = _dot3(u, a)
    return (u[0] - k * a[0], u[1] - k * a[1], u[2] - k * a[2])


def _norm3(u: Vec) -> float:
    return math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])


def _div(x: float, y: float) -> float:
    """x / y with numpy's IEEE result for y == 0 (inf or NaN instead of ZeroDivisionError)."""
    if y != 0.0 or math.isnan(y):
        return x / y
    if x == 0.0 or math.isnan(x):
        return math.nan
    return math.copysign(math.inf, x) * math.copysign(1.0, y)


def _fmax(x: float, y: float) -> float:
    """np.maximum for floats (NaN propagates)."""
    return x if (x >= y or math.isnan(x)) else y


#: edge_wheels of one sample, by its support tuple (16 possible sets).
_EDGE_WHEELS_ONE: dict[tuple[bool, ...], np.ndarray] = {}


def _edge_wheels_one(support: tuple[bool, ...]) -> np.ndarray:
    """edge_wheels of one support set (4,) as a (1, 4, 2) array (cached; a fresh copy)."""
    ew = _EDGE_WHEELS_ONE.get(support)
    if ew is None:
        ew = _EDGE_WHEELS_ONE[support] = edge_wheels(np.array([support], dtype=bool))
    return ew.copy()


def _edge_one(pa: Vec, pb: Vec, c: Vec, F: Vec, Mo: Vec, nc: Vec, W: float, defined: bool
              ) -> tuple[float, float, float, float, float, float]:
    """(ssm, nesm, dsm, theta numerator, theta denominator, |f*|) of one edge pa -> pb."""
    d = _sub(pb, pa) if defined else (1.0, 0.0, 0.0)
    nd = _norm3(d)
    a = (_div(d[0], nd), _div(d[1], nd), _div(d[2], nd))
    ca = _sub(c, pa)
    ssm = _div(-(d[0] * ca[1] - d[1] * ca[0]), math.sqrt(d[0] * d[0] + d[1] * d[1]))
    r = _reject(ca, a)
    cos_psi = math.sqrt(min(max(1.0 - a[2] * a[2], 0.0), 1.0)) if not math.isnan(a[2]) else math.nan
    h = _fmax(_norm3(r) * cos_psi - r[2], 0.0)
    nesm = -h if ssm < 0 else h
    dsm = _dot3(_sub(Mo, _cross3(pa, F)), a) / W
    l_vec = _reject(_sub(pb, c), a)
    l_len = _fmax(_norm3(l_vec), _EPS)
    l_hat = (l_vec[0] / l_len, l_vec[1] / l_len, l_vec[2] / l_len)
    f_perp = _reject(F, a)
    f_n = _cross3(l_hat, _scale(a, _dot3(nc, a)))
    f_star = (f_perp[0] + f_n[0] / l_len, f_perp[1] + f_n[1] / l_len, f_perp[2] + f_n[2] / l_len)
    return ssm, nesm, dsm, _dot3(_cross3(f_star, l_hat), a), _dot3(f_star, l_hat), _norm3(f_star)


def _criteria_one(P: np.ndarray, c: np.ndarray, F: np.ndarray, Mo: np.ndarray, W: float,
                  support: np.ndarray, hull: np.ndarray) -> CriteriaOutput:
    """criteria() of one sample (P (4, 3), c, F, Mo (3,), support and its hull wheels (1, 4)):
    the same values."""
    sup = tuple(bool(x) for x in hull[0])
    ew = _edge_wheels_one(sup)
    defined = bool(ew[0, 0, 0] >= 0)
    pts = [tuple(p) for p in P.tolist()]
    cv, Fv, Mv = tuple(c.tolist()), tuple(F.tolist()), tuple(Mo.tolist())
    nc = _sub(Mv, _cross3(cv, Fv))
    cols = [_edge_one(pts[max(int(i), 0)], pts[max(int(j), 0)], cv, Fv, Mv, nc, W, defined)
            for i, j in ew[0].tolist()]
    ssm, nesm, dsm, ty, tx, fs_len = (list(v) for v in zip(*cols))
    theta = np.arctan2(np.array([ty]), np.array([tx]))[0].tolist()
    f_min = _EPS * max(W, 1.0)
    theta = [t if fs > f_min else 0.0 for t, fs in zip(theta, fs_len)]
    f_len = _norm3(Fv)
    fasm = [t * f_len for t in theta]
    vals = np.array([fasm, theta, ssm, nesm, dsm])             # (5, 4)
    if sum(sup) == 2:
        vals = -np.abs(vals)
    if not defined:
        vals[:] = np.nan
    mins = vals.min(axis=1)
    return CriteriaOutput(
        force_angle=vals[0:1], force_angle_angle=vals[1:2], static_margin=vals[2:3], energy_margin=vals[3:4],
        dynamic_margin=vals[4:5], force_angle_min=mins[0:1], static_margin_min=mins[2:3],
        energy_margin_min=mins[3:4], dynamic_margin_min=mins[4:5], edge_wheels=ew, support=support,
    )


def force_angle_threshold(margin_threshold: float, weight: float, com_height: float) -> float:
    """A Force-Angle threshold (N) comparable with a margin threshold in metres.

    A rover at rest whose centre of mass is ``com_height`` (m) above an edge and
    ``margin_threshold`` (m) inside it horizontally has theta = atan(margin / height), so
    beta = weight * atan(margin_threshold / com_height).
    """
    if not (com_height > 0 and weight > 0 and np.isfinite(margin_threshold)):
        raise ValueError("force_angle_threshold: com_height and weight must be positive")
    return float(weight * math.atan2(margin_threshold, com_height))


def energy_margin_threshold(margin_threshold: float, com_height: float) -> float:
    """A normalised-energy threshold (m of rise) comparable with a horizontal margin threshold.

    The same rover at rest (centre of mass ``com_height`` above a level edge and
    ``margin_threshold`` inside it) must rise sqrt(margin^2 + height^2) - height to tip. NESM is a
    height, not a horizontal distance: with the same number in metres it would warn for rovers
    whose static margin is several times the threshold.
    """
    if not (com_height > 0 and np.isfinite(margin_threshold)):
        raise ValueError("energy_margin_threshold: com_height must be positive")
    return float(math.hypot(margin_threshold, com_height) - com_height)


# --------------------------------------------------------------------------- time to tip

@dataclass
class TimeToTipConfig:
    """Parameters of :class:`TimeToTip`.

    window: length (s) of the sliding window of past samples fitted (> 0).
    min_samples: fewest samples in the window for a prediction (>= order + 1).
    horizon: predictions further ahead than this (s) count as none (+inf) (> 0).
    order: 1 (linear, default) or 2 (quadratic) least-squares fit.
    warn_time: the WARN-early threshold (s) used by :meth:`TimeToTip.warn` (> 0).
    """

    window: float = 2.0
    min_samples: int = 5
    horizon: float = 60.0
    order: int = 1
    warn_time: float = 3.0

    def validate(self) -> None:
        for name in ("window", "horizon", "warn_time"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"time-to-tip parameter '{name}' must be a positive finite number, got {v!r}")
        if isinstance(self.order, bool) or self.order not in (1, 2):
            raise ValueError(f"time-to-tip parameter 'order' must be 1 or 2, got {self.order!r}")
        ms = self.min_samples
        if isinstance(ms, bool) or not isinstance(ms, (int, np.integer)) or ms < self.order + 1:
            raise ValueError(f"time-to-tip parameter 'min_samples' must be an integer >= order + 1 "
                             f"({self.order + 1}), got {ms!r}")


class TimeToTip:
    """Causal time-to-tip predictor (see the module docstring for the method), compiled:
    criteria/time_to_tip_kernel.py (`series`: the window and fit the level policy uses too; the
    plain version, the tests' oracle: criteria/reference/time_to_tip.py).

    update(t, margin) per sample (t in s, strictly increasing; a time not after the previous one
    starts a new history, as after a replay restart); margin in any unit (the root does not
    depend on it). A NaN margin (UNKNOWN cycle) returns NaN and is not added to the history.
    """

    def __init__(self, config: TimeToTipConfig | None = None) -> None:
        self.config = config or TimeToTipConfig()
        self.config.validate()
        c = self.config
        self._cfg = ttk.config_array(c.window, c.horizon, c.order, c.min_samples)
        self.reset()

    def reset(self) -> None:
        self._window = np.empty((2, ttk.CAPACITY))
        self._head_count = np.zeros(2, np.int64)
        self.value = math.inf

    def _advance(self, t: np.ndarray, margin: np.ndarray) -> np.ndarray:
        if not np.isfinite(t).all():
            bad = t[~np.isfinite(t)][0]
            raise ValueError(f"time-to-tip: non-finite time {float(bad)!r}")
        head, count = int(self._head_count[0]), int(self._head_count[1])
        self._window = ttk.room(self._window, head, count, t.shape[0])
        out = np.empty(t.shape[0])
        ttk.series(t, margin, self._window, self._head_count, self._cfg, out)
        if out.shape[0]:
            self.value = float(out[-1])
        return out

    def update(self, t: float, margin: float) -> float:
        """Advance to time t (s) with the driving margin; returns the predicted time to tip (s)."""
        return float(self._advance(np.array([float(t)]), np.array([float(margin)]))[0])

    def run(self, t: np.ndarray, margin: np.ndarray) -> np.ndarray:
        """Time to tip (N,) s for a series, as repeated `update` calls from a fresh history."""
        t = np.ascontiguousarray(t, dtype=float)
        margin = np.ascontiguousarray(margin, dtype=float)
        if t.shape != margin.shape or t.ndim != 1:
            raise ValueError("time-to-tip: t and margin must be 1-D arrays of the same length")
        self.reset()
        return self._advance(t, margin)

    def warn(self, time_to_tip: np.ndarray | float) -> np.ndarray:
        """The WARN-early rule with this config's warn_time."""
        return warn_early(time_to_tip, self.config.warn_time)


def warn_early(time_to_tip: np.ndarray | float, threshold: float) -> np.ndarray:
    """WARN-early rule: True where the predicted time to tip (s) is below threshold (s).

    NaN (unknown) never warns; 0 (margin already reached) always does.
    """
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not math.isfinite(threshold) \
            or threshold <= 0:
        raise ValueError(f"warn_early: threshold must be a positive finite number, got {threshold!r}")
    ttt = np.asarray(time_to_tip, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.where(np.isnan(ttt), False, ttt < threshold)
