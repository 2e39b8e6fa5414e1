"""Peer stability criteria next to the thesis margin, and a time-to-tip predictor.

Everything here works on a :class:`~rover_stability.model.rover_model.ModelOutput` (or any object with the
same fields, see :class:`CriteriaInput`): REP 103 axes (x forward, y left, z up) in the
gravity-aligned frame at the platform centre, physical wheel order RF, RR, LF, LR, edge order
FRONT, REAR, LEFT, RIGHT (``frames.EDGES``), vectorised over N samples. Sign convention of every
criterion, as for the thesis margins: positive = stable, zero = tipping about that edge,
negative = past it.

The criteria of N samples are one compiled call (criteria_kernel.criteria_rows, numba: each
sample on its own, so a sample alone, as the node's cycle, gives the bits it gives among the
others, as evaluate's recording); their numpy formulation is the test oracle
(criteria/reference/peer_criteria_numpy.py).

Support polygon and edges
-------------------------
The edges pair the wheels as contact.py does (front = RF + LF, rear = RR + LR, left = LF + LR,
right = RF + RR). Each edge is the tip-over axis through its two contact points, directed
CLOCKWISE seen from above (LF -> RF, RR -> LR, LR -> LF, RF -> RR; the numbering of Papadopoulos
& Rey), so that with the right-hand rule a positive moment about the axis presses the other
wheels onto the ground (restoring). The polygon is the model's support polygon
(model/support.py; the same side test as the model kernel's, model/kernel._edge_side): the convex
hull of the supporting wheels' contacts seen along the support normal. A supporting wheel inside the hull of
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
from typing import Any, Protocol

import numpy as np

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
#: HINT_NO_CONTACT as the hints' dtype (a comparison without a scalar conversion).
_HINT_NO_CONTACT = np.uint8(HINT_NO_CONTACT)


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
    return np.not_equal(contact_hint, _HINT_NO_CONTACT)


def edge_wheels(support: np.ndarray) -> np.ndarray:
    """(N, 4, 2) start/end wheel of each edge's axis for a support set (N, 4) bool.

    A start wheel out of the support set is replaced by the previous supporting wheel of the
    clockwise cycle, an end wheel by the next one (so the triangle's side spans the gap). Rows
    with fewer than two supporting wheels get -1.
    """
    support = np.ascontiguousarray(support, dtype=np.bool_)
    if support.ndim != 2 or support.shape[1] != 4:
        raise ValueError(f"edge_wheels: support must have shape (N, 4), got {support.shape}")
    out = np.empty((support.shape[0], 4, 2), np.int64)
    _compiled().edge_wheels_rows(support, out)
    return out


def hull_wheels(out: CriteriaInput, support: np.ndarray) -> np.ndarray:
    """(N, 4) bool: the supporting wheels that are vertices of the support polygon, the convex
    hull of their contacts seen along the support normal (the normalised sum of `out`'s surface
    normals; vertical normals when `out` has none), by the model's own side test: for a
    ModelOutput and its own support set, the polygon of its edge_margin."""
    P, nrm, _, _, _, _, support = _kernel_arrays(out, support)
    hull = np.empty(support.shape, np.bool_)
    _compiled().hull_rows(P, nrm, support, hull)
    return hull


def _kernel_arrays(out: CriteriaInput, support: np.ndarray | None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """The kernel's arrays of `out` and a support set, checked: contact points, surface normals
    ((N, 4, 3), or (1, 4, 3) vertical ones for every sample), centre of mass, applied force and
    moment, the weight and the support (N, 4) bool (default all four wheels)."""
    P = np.ascontiguousarray(out.contact_points, dtype=np.float64)           # (N, 4, 3)
    c = np.ascontiguousarray(out.centre_of_mass, dtype=np.float64)           # (N, 3)
    F = np.ascontiguousarray(out.applied_force, dtype=np.float64)            # (N, 3)
    Mo = np.ascontiguousarray(out.applied_moment, dtype=np.float64)          # (N, 3)
    W = float(out.weight)
    n = P.shape[0] if P.ndim else 0
    if P.shape != (n, 4, 3) or c.shape != (n, 3) or F.shape != (n, 3) or Mo.shape != (n, 3):
        raise ValueError("criteria: expected contact_points (N, 4, 3) and centre_of_mass, "
                         "applied_force, applied_moment (N, 3)")
    if not (math.isfinite(W) and W > 0):
        raise ValueError(f"criteria: the weight must be positive, got {W!r}")
    normals = getattr(out, "surface_normals", None)
    if normals is None:
        nrm = _compiled().VERTICAL_NORMALS
    else:
        nrm = np.ascontiguousarray(normals, dtype=np.float64)
        if nrm.shape != (n, 4, 3):
            raise ValueError(f"criteria: surface_normals must have shape ({n}, 4, 3), got {nrm.shape}")
    if support is None:
        support = np.ones((n, 4), dtype=np.bool_)
    support = np.ascontiguousarray(support, dtype=np.bool_)
    if support.shape != (n, 4):
        raise ValueError(f"criteria: support must have shape ({n}, 4), got {support.shape}")
    return P, nrm, c, F, Mo, W, support


def criteria(out: CriteriaInput, support: np.ndarray | None = None) -> CriteriaOutput:
    """The four peer criteria per edge for N samples (see the module docstring for the formulas),
    computed by criteria_kernel.criteria_rows sample by sample (the same bits for a sample alone
    as among others).

    out: a ModelOutput (or a CriteriaInput). support: (N, 4) bool wheels spanning the support
    polygon (default all four; pass support_from_hint(inp.contact_hint) for the wheels known to
    be on the ground).
    """
    ck = _kernel or _compiled()
    P, nrm, c, F, Mo, W, support = _kernel_arrays(out, support)
    n = P.shape[0]
    values = np.empty((ck.N_VALUES, n, 4))
    minima = np.empty((ck.N_VALUES, n))
    ew = np.empty((n, 4, 2), np.int64)
    ck.criteria_rows(P, nrm, c, F, Mo, W, support, values, minima, ew)
    return CriteriaOutput(
        force_angle=values[ck.FORCE_ANGLE], force_angle_angle=values[ck.FORCE_ANGLE_ANGLE],
        static_margin=values[ck.STATIC_MARGIN], energy_margin=values[ck.ENERGY_MARGIN],
        dynamic_margin=values[ck.DYNAMIC_MARGIN], force_angle_min=minima[ck.FORCE_ANGLE],
        static_margin_min=minima[ck.STATIC_MARGIN], energy_margin_min=minima[ck.ENERGY_MARGIN],
        dynamic_margin_min=minima[ck.DYNAMIC_MARGIN], edge_wheels=ew, support=support,
    )


#: criteria_kernel once imported (it imports this module's tables, so not at the top).
_kernel: Any = None


def _compiled() -> Any:
    """The compiled criteria (criteria_kernel), imported on first use."""
    global _kernel
    if _kernel is None:
        from rover_stability.criteria import criteria_kernel

        _kernel = criteria_kernel
    return _kernel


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


def _earliest_positive_root(coef: np.ndarray, horizon: float) -> float:
    """Earliest root tau in (0, horizon] of c0 + c1 tau (+ c2 tau^2); +inf if none. c0 > 0."""
    c0, c1 = float(coef[0]), float(coef[1])
    c2 = float(coef[2]) if len(coef) > 2 else 0.0
    roots: list[float] = []
    if c2 == 0.0 or abs(c2) * horizon ** 2 < 1e-12 * (abs(c0) + abs(c1) * horizon):
        if c1 < 0.0:
            roots.append(-c0 / c1)
    else:
        disc = c1 * c1 - 4.0 * c2 * c0
        if disc >= 0.0:
            sq = math.sqrt(disc)
            q = -0.5 * (c1 + math.copysign(sq, c1))            # numerically stable pair
            if q != 0.0:
                roots.extend([q / c2, c0 / q])
    pos = [x for x in roots if x > 0.0 and math.isfinite(x)]
    if not pos:
        return math.inf
    tau = min(pos)
    return tau if tau <= horizon else math.inf


def _window_sums(s: np.ndarray, m: np.ndarray, order: int) -> np.ndarray:
    """(..., 3 * order + 2, W) running sums along the samples (np.cumsum: in sample order) of
    s^0 .. s^(2 order) and s^0 m .. s^order m (s, m: (..., W))."""
    powers = [np.ones_like(s), s]
    for _ in range(2, 2 * order + 1):
        powers.append(powers[-1] * s)
    terms = powers + [powers[k] * m for k in range(order + 1)]
    return np.cumsum(np.stack(terms, axis=-2), axis=-1)


def _fit_coefficients(S: list[Any], B: list[Any], order: int, window: float) -> list[Any]:
    """The least-squares polynomial's coefficients in tau (s) from the normal equations'
    sums (Cramer's rule, written once for Python floats and numpy arrays alike, so both give
    the same bits): S[k] = sum s^k, B[k] = sum s^k m, s = tau / window."""
    if order == 1:
        det = S[0] * S[2] - S[1] * S[1]
        c = [(B[0] * S[2] - S[1] * B[1]) / det, (S[0] * B[1] - S[1] * B[0]) / det]
    else:
        a, b_, c_, d, e = S[0], S[1], S[2], S[3], S[4]      # A = [[a b c], [b c d], [c d e]]
        m00, m01, m02 = c_ * e - d * d, b_ * e - d * c_, b_ * d - c_ * c_
        det = a * m00 - b_ * m01 + c_ * m02
        x0 = (B[0] * m00 - b_ * (B[1] * e - d * B[2]) + c_ * (B[1] * d - c_ * B[2])) / det
        x1 = (a * (B[1] * e - d * B[2]) - B[0] * m01 + c_ * (b_ * B[2] - B[1] * c_)) / det
        x2 = (a * (c_ * B[2] - B[1] * d) - b_ * (b_ * B[2] - B[1] * c_) + B[0] * m02) / det
        c = [x0, x1, x2]
    scale = 1.0
    out = []
    for ck in c:                                             # back to tau in seconds
        out.append(ck / scale)
        scale = scale * window
    return out


def _root_of(coef0: Any, coef1: Any, horizon: float) -> Any:
    """_earliest_positive_root of a line c0 + c1 tau (c0 > 0), for floats and arrays alike."""
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.where(coef1 < 0.0, -coef0 / coef1, np.inf)
    return np.where((root > 0.0) & np.isfinite(root) & (root <= horizon), root, np.inf)


def fit_time_to_tip(s: np.ndarray, m: np.ndarray, count: np.ndarray, config: TimeToTipConfig) -> np.ndarray:
    """The time to tip (r,) s of r windows at once, as TimeToTip.update computes each: the
    least-squares polynomial of config.order through the window's samples, its earliest root
    ahead (0 where the fitted margin now is <= 0, +inf without a root in (0, horizon]).

    s: (r, W) scaled times tau / window (oldest first; the newest 0), m: (r, W) margins,
    count: (r,) samples per row (the first count entries). The sums accumulate in sample order
    and the solve is one closed form, so a row gives the same bits here as alone in
    TimeToTip.update (pipeline.batch relies on it)."""
    order = int(config.order)
    sums = _window_sums(s, m, order)
    last = np.asarray(count, dtype=np.intp) - 1
    at = np.take_along_axis(sums, last[:, None, None], axis=-1)[:, :, 0]
    n_s = 2 * order + 1
    coef = _fit_coefficients([at[:, k] for k in range(n_s)], [at[:, n_s + k] for k in range(order + 1)],
                             order, config.window)
    if order == 1:
        root = _root_of(coef[0], coef[1], config.horizon)
    else:
        root = np.array([_earliest_positive_root(np.array(row), config.horizon)
                         for row in zip(*(c.tolist() for c in coef))])
    return np.where(coef[0] <= 0.0, 0.0, root)


def _fit_one(s: np.ndarray, m: np.ndarray, config: TimeToTipConfig) -> float:
    """fit_time_to_tip of one window (s, m: (W,)): the same sums (np.cumsum, in sample order),
    the same closed form and root, in scalar code."""
    order = int(config.order)
    powers = [s]
    for _ in range(2, 2 * order + 1):
        powers.append(powers[-1] * s)
    S = [float(len(s))] + [float(np.cumsum(p)[-1]) for p in powers]
    B = [float(np.cumsum(m)[-1])] + [float(np.cumsum(powers[k] * m)[-1]) for k in range(order)]
    coef = _fit_coefficients(S, B, order, config.window)
    if coef[0] <= 0.0:
        return 0.0
    if order == 2:
        return _earliest_positive_root(np.array(coef), config.horizon)
    c0, c1 = coef
    if c1 < 0.0:
        root = -c0 / c1
        if root > 0.0 and math.isfinite(root) and root <= config.horizon:
            return root
    return math.inf


class _SampleWindow:
    """(t, margin) samples in arrival order in two growing numpy buffers: appending and dropping
    the oldest are O(1), and the window is a view (no list -> array copy per update)."""

    def __init__(self, capacity: int = 256) -> None:
        self._t = np.empty(capacity)
        self._m = np.empty(capacity)
        self._head = 0
        self._tail = 0

    def __len__(self) -> int:
        return self._tail - self._head

    def clear(self) -> None:
        self._head = self._tail = 0

    def last_t(self) -> float:
        return float(self._t[self._tail - 1])

    def append(self, t: float, m: float) -> None:
        if self._tail == len(self._t):
            n = len(self)
            if n * 2 > len(self._t):                           # more than half full: grow
                self._t = np.concatenate([self._t[self._head:self._tail], np.empty(len(self._t))])
                self._m = np.concatenate([self._m[self._head:self._tail], np.empty(len(self._m))])
            else:                                              # move the window to the front
                self._t[:n] = self._t[self._head:self._tail]
                self._m[:n] = self._m[self._head:self._tail]
            self._head, self._tail = 0, n
        self._t[self._tail] = t
        self._m[self._tail] = m
        self._tail += 1

    def drop_before(self, t_min: float) -> None:
        """Drop the oldest samples with t < t_min."""
        t = self._t
        while self._head < self._tail and t[self._head] < t_min:
            self._head += 1

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, margin) views of the window (valid until the next append)."""
        return self._t[self._head:self._tail], self._m[self._head:self._tail]


class TimeToTip:
    """Causal time-to-tip predictor (see the module docstring for the method).

    update(t, margin) per sample (t in s, strictly increasing; a time not after the previous one
    starts a new history, as after a replay restart); margin in any unit (the root does not
    depend on it). A NaN margin (UNKNOWN cycle) returns NaN and is not added to the history.
    """

    def __init__(self, config: TimeToTipConfig | None = None) -> None:
        self.config = config or TimeToTipConfig()
        self.config.validate()
        self.reset()

    def reset(self) -> None:
        self._window = _SampleWindow()
        self.value = math.inf

    def update(self, t: float, margin: float) -> float:
        """Advance to time t (s) with the driving margin; returns the predicted time to tip (s)."""
        t = float(t)
        margin = float(margin)
        if not math.isfinite(t):
            raise ValueError(f"time-to-tip: non-finite time {t!r}")
        if math.isnan(margin):
            self.value = math.nan
            return self.value
        w = self._window
        if len(w) and t <= w.last_t():
            w.clear()
        w.append(t, margin)
        c = self.config
        w.drop_before(t - c.window)
        if margin <= 0.0:
            self.value = 0.0
            return self.value
        if len(w) < c.min_samples:
            self.value = math.inf
            return self.value
        tw, m = w.arrays()
        s = (tw - t) / c.window                                # scaled tau in [-1, 0]
        if s[0] >= 0.0:                                        # np.ptp(s) <= 0: s increases, s[-1] = 0
            self.value = math.inf
            return self.value
        self.value = _fit_one(s, m, c)
        return self.value

    def run(self, t: np.ndarray, margin: np.ndarray) -> np.ndarray:
        """Time to tip (N,) s for a series, as repeated `update` calls from a fresh history."""
        t = np.asarray(t, dtype=float)
        margin = np.asarray(margin, dtype=float)
        if t.shape != margin.shape or t.ndim != 1:
            raise ValueError("time-to-tip: t and margin must be 1-D arrays of the same length")
        self.reset()
        out = np.empty(len(t))
        for i in range(len(t)):
            out[i] = self.update(t[i], margin[i])
        return out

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
