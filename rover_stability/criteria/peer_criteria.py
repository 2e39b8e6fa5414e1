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
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from rover_stability.criteria import time_to_tip_kernel as ttk
from rover_stability.model.attitude import HINT_NO_CONTACT
from rover_stability.model.frames import WHEELS
from rover_stability.model.kernel_runtime import kernel_array

if TYPE_CHECKING:
    from rover_stability.model.rover_model import ModelOutput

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


_F64, _BOOL = np.dtype(np.float64), np.dtype(np.bool_)


def _kernel_arrays(out: CriteriaInput, support: np.ndarray | None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """The kernel's arrays of `out` and a support set, checked: contact points, surface normals
    ((N, 4, 3), or (1, 4, 3) vertical ones for every sample), centre of mass, applied force and
    moment, the weight and the support (N, 4) bool (default all four wheels)."""
    P = kernel_array(out.contact_points, _F64)                               # (N, 4, 3)
    c = kernel_array(out.centre_of_mass, _F64)                               # (N, 3)
    F = kernel_array(out.applied_force, _F64)                                # (N, 3)
    Mo = kernel_array(out.applied_moment, _F64)                              # (N, 3)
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
        nrm = kernel_array(normals, _F64)
        if nrm.shape != (n, 4, 3):
            raise ValueError(f"criteria: surface_normals must have shape ({n}, 4, 3), got {nrm.shape}")
    if support is None:
        support = np.ones((n, 4), dtype=np.bool_)
    support = kernel_array(support, _BOOL)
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
    return _criteria_rows(*_kernel_arrays(out, support))


def model_criteria(out: ModelOutput, support: np.ndarray) -> CriteriaOutput:
    """`criteria` of a RoverModel output (ModelOutput) and a support set (n, 4) bool made for it
    (support_from_hint), without the argument checks: RoverModel's output arrays already are what
    the kernel takes (C-contiguous, writable float64 of the documented shapes, surface normals
    included) — the known cycles' stages (pipeline/known_cycles.py) pass them as they are."""
    return _criteria_rows(out.contact_points, out.surface_normals, out.centre_of_mass, out.applied_force,
                          out.applied_moment, out.weight, support)


def _criteria_rows(P: np.ndarray, nrm: np.ndarray, c: np.ndarray, F: np.ndarray, Mo: np.ndarray, W: float,
                   support: np.ndarray) -> CriteriaOutput:
    """criteria_kernel.criteria_rows on the kernel's arrays (`_kernel_arrays`) -> CriteriaOutput."""
    ck = _kernel or _compiled()
    n = P.shape[0]
    values = np.empty((ck.N_VALUES, n, 4))
    minima = np.empty((ck.N_VALUES, n))
    ew = np.empty((n, 4, 2), np.int64)
    ck.criteria_rows(P, nrm, c, F, Mo, W, support, values, minima, ew)
    return criteria_output(values, minima, ew, support)


def criteria_output(values: np.ndarray, minima: np.ndarray, ew: np.ndarray, support: np.ndarray) -> CriteriaOutput:
    """CriteriaOutput of criteria_kernel.criteria_rows' outputs (values (5, n, 4), minima (5, n),
    ew (n, 4, 2)) and the support set (n, 4) bool they were computed on: views."""
    ck = _kernel or _compiled()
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
