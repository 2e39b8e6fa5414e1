"""The admissible acceleration envelope: how far the platform's linear acceleration may move along
x (forward/back) and along y (left/right), the other components as measured, before the minimum
margin per weight reaches the alarm level (pure numpy, no ROS).

Definition. For one model input with platform acceleration a0 (m/s^2; ModelInput's frame: the
gravity-aligned frame turned with the platform's heading, REP 103 axes), and an axis k in
{x, y}, let g_e(s) = margin_per_weight_e(a0 + s e_k) - level (m) for every edge e the model
reports (ModelOutput.margin_per_weight: whatever edges and margins the model gives), and
g(s) = min_e g_e(s). The envelope along k is the interval [lo, hi] of accelerations a_k with
g > 0 that contains a0_k:

* hi = a0_k + s_hi, s_hi the first s > 0 with g(s) = 0 (+inf when none), limited by the edge
  whose margin reaches the level there (``edge_max``); lo likewise towards negative s.
* When the measured state itself is not admissible (g(0) <= 0, the monitor is in ALARM), the
  interval is the admissible one nearest to a0_k along the axis (the accelerations the rover
  must be brought to); lo > a0_k or hi < a0_k then shows the direction. With no admissible
  acceleration along the axis at all, both are NaN (and the edges -1).

Method. For a fixed set of supporting wheels and a fixed joint state the loads are affine in
the platform's linear acceleration: the inertial force of every link is -m_i a (physical
convention; +m_i a in the thesis convention), so the applied load, the minimum-norm normal
forces (N = A^T lambda, lambda solving a linear system while the contact set is fixed) and every
edge moment are affine in a. So:
1. one batched RoverModel.evaluate call scans both axes in both directions (FINE_STEP 0.25
   m/s^2 up to FINE_RANGE 10 m/s^2 from the measurement, then COARSE_STEP 1 m/s^2 up to
   SEARCH_LIMIT 30 m/s^2) and brackets the first crossings of the level (entry and exit);
2. on a bracket whose ends have the same contact flags, the margins are affine between the two
   evaluations at its ends, so each edge's crossing follows in closed form (the first edge to
   reach the level bounds the range); a second batched call confirms every such crossing on the
   model (|margin/W - level| <= MARGIN_TOLERANCE with the same contact flags);
3. where the support changes inside a bracket (the contact flags at its ends differ: a wheel
   lifting or regaining contact), or the crossing is not confirmed (the current model's one- and
   two-wheel fallbacks jump without a contact change; the thesis convention's case logic), the
   bracket is narrowed on the model's own margin, NARROW_POINTS points per batched call, to
   CROSSING_TOLERANCE (1e-10 m/s^2); the reported bound is on the admissible side.
Every bound is thus a crossing of the model's own margin_min_per_weight (tested against
bisection on RoverModel.step to 1e-6 m/s^2). What the scan cannot see: an excursion below the
level narrower than one scan cell (it needs two support changes within 0.25 m/s^2). Beyond
SEARCH_LIMIT a bound is reported as unbounded (+-inf).

Cost: two batched model calls per cycle (about 230 samples, then up to 4) when the support
does not change inside a bracket; 6-7 more per bracket that must be narrowed.

acceleration_of(model, inp, out): the measured acceleration vector the model used, also when
ModelInput.linear_acceleration is None (the thesis's a4 theta4'' of the front wheels along the
platform's forward axis).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rover_stability.model import frames as fr
from rover_stability.model.attitude import kinematic_attitude
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel
from rover_stability.model.support import PAIR_NAMES, pair_name

#: Axes of the envelope: index into the linear acceleration (x forward, y left).
AXES = ("x", "y")
#: The scan: FINE_STEP (m/s^2) up to FINE_RANGE from the measured acceleration, then COARSE_STEP.
FINE_STEP = 0.25
FINE_RANGE = 10.0
COARSE_STEP = 1.0
#: Searches end this far from the measured acceleration (m/s^2): beyond, a bound is +-inf.
SEARCH_LIMIT = 30.0
#: A crossing on an affine piece is accepted when |margin/W - level| <= this (m) there; a
#: bracket that is not affine is narrowed to CROSSING_TOLERANCE (m/s^2).
MARGIN_TOLERANCE = 1e-12
CROSSING_TOLERANCE = 1e-10
#: Points per batched model call when a bracket is narrowed down.
NARROW_POINTS = 24


@dataclass(frozen=True)
class AxisEnvelope:
    """The admissible interval [lo, hi] of one acceleration component (m/s^2) and the edges that
    bound it (index into ModelOutput.margin, -1 for an unbounded side or no interval)."""

    lo: float
    hi: float
    edge_lo: int
    edge_hi: int


@dataclass(frozen=True)
class AccelerationEnvelope:
    """The envelope of one sample: ``x`` and ``y`` (AxisEnvelope), the measured acceleration
    (3,) m/s^2 the ranges are around, the level they keep the margin above (m), and the slope of
    the minimum edge's margin per weight with respect to ax and ay at the measured acceleration
    (m per m/s^2; ``min_edge`` is that edge)."""

    x: AxisEnvelope
    y: AxisEnvelope
    measured: np.ndarray
    level: float
    min_edge: int
    slope_x: float
    slope_y: float

    @property
    def ax_min(self) -> float:
        return self.x.lo

    @property
    def ax_max(self) -> float:
        return self.x.hi

    @property
    def ay_min(self) -> float:
        return self.y.lo

    @property
    def ay_max(self) -> float:
        return self.y.hi


#: The envelope of an UNKNOWN cycle: every value NaN, edges -1.
UNKNOWN_AXIS = AxisEnvelope(math.nan, math.nan, -1, -1)


def unknown_envelope(level: float = math.nan) -> AccelerationEnvelope:
    return AccelerationEnvelope(UNKNOWN_AXIS, UNKNOWN_AXIS, np.full(3, math.nan), level, -1, math.nan, math.nan)


def edge_name(edge: int) -> str:
    """Name of an edge index of the envelope ("" for -1): the four sides by frames.EDGES (as
    StabilityMargin.min_edge_name), the diagonals by support.pair_name."""
    if 0 <= edge < len(fr.EDGES):
        return fr.EDGES[edge]
    return pair_name(edge) if 0 <= edge < len(PAIR_NAMES) else ""


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rx(roll) Ry(pitch) Rz(yaw) (REP 103, the model's attitude convention)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rx @ ry @ rz


def heading_frame_input(model: RoverModel, inp: ModelInput, out: ModelOutput) -> ModelInput:
    """Sample 0 of `inp` restated in the frame the model computes in (gravity-aligned, turned with
    the platform's heading): attitude [roll, pitch, 0] from the model's output (its roll and
    pitch are already in that frame; the loads do not depend on the heading), and the platform
    acceleration the model used in that frame (:func:`acceleration_of`). The model gives the
    same output on it (test_acceleration_envelope); its linear_acceleration x is forward, y left."""
    one = inp.sample(0) if len(inp) != 1 else inp
    roll, pitch = float(out.attitude[0, 0]), float(out.attitude[0, 1])
    if one.attitude is None:
        # the kinematic attitude the model computed (eqs 2.34-2.60, with its odometry yaw)
        att = kinematic_attitude(model.params, fr.joints_to_thesis_legs(one.joint_position),
                                 fr.wheels_from_physical(one.ground_height),
                                 fr.wheels_from_physical(one.slope_longitudinal),
                                 fr.wheels_from_physical(one.contact_hint))
        one = replace(one, attitude=fr.attitude_to_rep(att))
    assert one.attitude is not None
    turn = np.eye(3)
    if float(one.attitude[0, 2]) != 0.0:
        # the heading: the horizontal projection of the platform's left axis (model.py); the
        # model turns the given vectors by minus it
        left = _rotation(*(float(v) for v in one.attitude[0]))[:, 1]
        turn = _rotation(0.0, 0.0, -math.atan2(-left[0], left[1]))
    if one.linear_acceleration is None:
        a = acceleration_of(model, one, out)
    else:
        a = turn @ np.asarray(one.linear_acceleration[0], dtype=float)

    def turned(v: np.ndarray | None) -> np.ndarray | None:
        return None if v is None else (turn @ np.asarray(v[0], dtype=float))[None, :]

    return replace(one, attitude=np.array([[roll, pitch, 0.0]]), linear_acceleration=a[None, :],
                   angular_velocity=turned(one.angular_velocity),
                   angular_acceleration=turned(one.angular_acceleration))


def acceleration_of(model: RoverModel, inp: ModelInput, out: ModelOutput) -> np.ndarray:
    """(3,) for linear_acceleration None: the platform acceleration the model used for sample 0
    (m/s^2, heading frame): the thesis's a4 theta4'' (mean of the front wheels, left/right signs
    as in locomotion_DN.m) along the platform's forward axis Rx(roll) Ry(pitch) e_x, with the
    model's roll and pitch. For a given linear_acceleration: that vector."""
    if inp.linear_acceleration is not None:
        return np.array(inp.linear_acceleration[0], dtype=float)
    legs = fr.joints_to_thesis_legs(np.asarray(inp.joint_acceleration, dtype=float)[:1])  # (1, 4, 4)
    a_fwd = float(model.params.a[3] * (legs[0, 0, 3] - legs[0, 2, 3]) / 2.0)
    roll, pitch = float(out.attitude[0, 0]), float(out.attitude[0, 1])
    return a_fwd * _rotation(roll, pitch, 0.0)[:, 0]


class _Line:
    """Margins and normal forces along one axis, evaluated on the model (cached per s); points
    may be prefetched in one RoverModel.evaluate call (one kernel call for several samples)."""

    def __init__(self, model: RoverModel, inp: ModelInput, a0: np.ndarray, axis: int, level: float) -> None:
        self.model, self.a0, self.axis, self.level = model, a0, axis, level
        self.inp = replace(inp.sample(0) if len(inp) != 1 else inp, linear_acceleration=None)
        self.evaluations = 0
        self._cache: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._minimum: dict[float, float] = {}

    def _inputs(self, points: list[float]) -> ModelInput:
        a = np.repeat(self.a0[None, :], len(points), axis=0)
        a[:, self.axis] += np.asarray(points)
        n = len(points)
        kw: dict[str, Any] = {
            f: (None if getattr(self.inp, f) is None else np.repeat(getattr(self.inp, f), n, axis=0))
              for f in ("joint_position", "joint_velocity", "joint_acceleration", "ground_height",
                        "slope_longitudinal", "slope_lateral", "contact_hint", "attitude", "angular_velocity",
                        "angular_acceleration")}
        return ModelInput(**kw, linear_acceleration=a)

    def todo(self, points: list[float]) -> list[float]:
        return sorted({float(p) for p in points if math.isfinite(p) and float(p) not in self._cache})

    def store(self, points: list[float], out: ModelOutput, first: int) -> None:
        """Per point: (g_e per edge (m; +inf where the pair is not an edge of the support), normal
        forces (N), contact flags with the edge mask appended, g = margin_min_per_weight - level).
        The edges are the model's: edge_margin_per_weight (the support polygon's, physical) or
        the four sides' margin_per_weight (thesis)."""
        per_edge = out.edge_margin_per_weight if self.model.convention == "physical" else out.margin_per_weight
        for i, p in enumerate(points, start=first):
            g = np.asarray(per_edge[i], dtype=float) - self.level
            edge = np.isfinite(g)
            self._cache[p] = (np.where(edge, g, math.inf), np.asarray(out.normal_force[i], dtype=float),
                              np.concatenate([np.asarray(out.in_contact[i], dtype=bool), edge]))
            self._minimum[p] = float(out.margin_min_per_weight[i]) - self.level

    def prefetch(self, points: list[float]) -> None:
        """Evaluate the points not yet cached in one batch."""
        _prefetch_lines([(self, points)])

    def at(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(g_e per edge (m), normal forces (N), in-contact flags) at a0 + s e_axis."""
        hit = self._cache.get(s)
        if hit is not None:
            return hit
        self.prefetch([s])
        return self._cache[s]

    def evaluated(self) -> list[float]:
        return list(self._cache)


def _prefetch_lines(requests: list[tuple[_Line, list[float]]]) -> None:
    """The points of several lines (the same model) in one RoverModel.evaluate call."""
    todo = [(line, line.todo(points)) for line, points in requests]
    todo = [(line, points) for line, points in todo if points]
    if not todo:
        return
    model = todo[0][0].model
    inputs = [line._inputs(points) for line, points in todo]
    with np.errstate(all="ignore"):
        out = model.evaluate(inputs[0] if len(inputs) == 1 else ModelInput.concatenate(inputs))
    first = 0
    for line, points in todo:
        line.evaluations += 1
        line.store(points, out, first)
        first += len(points)


def _narrow(line: _Line, a: float, b: float, keeps: Callable[[float], bool], tol: float) -> tuple[float, float]:
    """[a, b] narrowed around the first change of `keeps` (true at a, false at b) to |b - a| <= tol,
    NARROW_POINTS points per batched model call (6-7 calls from 1 m/s^2 to 1e-9)."""
    while abs(b - a) > tol:
        points = [a + (b - a) * k / (NARROW_POINTS + 1) for k in range(1, NARROW_POINTS + 1)]
        line.prefetch(points)
        prev = a
        for q in points:
            if not keeps(q):
                b = q
                break
            prev = q
        a = prev
    return a, b


def _g_min(line: _Line, s: float) -> float:
    """margin_min_per_weight - level at s (the model's own minimum)."""
    line.at(s)
    return line._minimum[s]


def scan_offsets(limit: float) -> list[float]:
    """The scan of one direction (m/s^2 from the measured acceleration, positive): FINE_STEP up
    to FINE_RANGE, then COARSE_STEP up to `limit`."""
    fine = [FINE_STEP * k for k in range(1, round(FINE_RANGE / FINE_STEP) + 1)]
    coarse = [FINE_RANGE + COARSE_STEP * k for k in range(1, int((limit - FINE_RANGE) / COARSE_STEP) + 1)]
    return fine + coarse


@dataclass
class _Bracket:
    """A crossing of the level between scan points a (side `a_inside`) and b."""

    line: _Line
    a: float
    b: float
    a_inside: bool
    guess: float = math.nan


def _brackets(line: _Line, direction: float, limit: float) -> tuple[_Bracket | None, _Bracket | None]:
    """(entry, exit) brackets of one direction from the scan: where g > 0 begins (None when it
    holds at 0, or never within the scan) and where it ends after that (None: unbounded)."""
    points = [0.0] + [direction * q for q in scan_offsets(limit)]
    inside = [_g_min(line, q) > 0 for q in points]
    entry = exit_ = None
    k = 0
    if not inside[0]:
        k = next((i for i, v in enumerate(inside) if v), -1)
        if k < 0:
            return None, None
        entry = _Bracket(line, points[k - 1], points[k], False)
    j = next((i for i in range(k, len(points)) if not inside[i]), -1)
    if j >= 0:
        exit_ = _Bracket(line, points[j - 1], points[j], True)
    return entry, exit_


def _guess(br: _Bracket) -> float:
    """The crossing on the affine piece through the bracket's ends (NaN when its contact flags
    differ: the support changes inside the cell). Exit: the first edge to reach the level;
    entry: the last edge to rise above it."""
    ga, _, fa = br.line.at(br.a)
    gb, _, fb = br.line.at(br.b)
    if not np.array_equal(fa, fb):
        return math.nan
    ts = []
    for e in range(len(ga)):
        if math.isfinite(ga[e]) and math.isfinite(gb[e]) and (ga[e] > 0) != (gb[e] > 0):
            ts.append(br.a + (br.b - br.a) * float(ga[e]) / float(ga[e] - gb[e]))
    if not ts:
        return math.nan
    return (min(ts, key=lambda t: abs(t - br.a)) if br.a_inside else max(ts, key=lambda t: abs(t - br.a)))


def _resolve(br: _Bracket) -> tuple[float, int]:
    """(the crossing on the admissible side, the edge whose margin reaches the level there)."""
    line, c = br.line, br.guess
    outside_point = br.b if br.a_inside else br.a
    if math.isfinite(c):
        g, _, f = line.at(c)
        if abs(_g_min(line, c)) <= MARGIN_TOLERANCE and np.array_equal(f, line.at(br.a)[2]):
            return c, int(np.argmin(g)) if br.a_inside else int(np.argmin(line.at(outside_point)[0]))
    # the support changes inside the cell, or the margin jumps: narrow the bracket on g itself
    a, b = _narrow(line, br.a, br.b, lambda q: (_g_min(line, q) > 0) == br.a_inside, CROSSING_TOLERANCE)
    inner, outer = (a, b) if br.a_inside else (b, a)
    return inner, int(np.argmin(line.at(outer)[0]))


def acceleration_envelope(model: RoverModel, inp: ModelInput, level: float, *, out: ModelOutput | None = None,
                          search_limit: float = SEARCH_LIMIT) -> AccelerationEnvelope:
    """The acceleration envelope of a one-sample input (see the module docstring): the ranges of
    ax and ay (m/s^2, the other components as measured) for which margin_min_per_weight stays
    above `level` (m). `out` is the model's output on `inp` when already computed. Raises what
    RoverModel.step raises on bad input."""
    if out is None:
        with np.errstate(all="ignore"):
            out = model.step(inp if len(inp) == 1 else inp.sample(0))
    inp = heading_frame_input(model, inp, out)
    assert inp.linear_acceleration is not None
    a0 = np.array(inp.linear_acceleration[0])
    lines = [_Line(model, inp, a0, axis, level) for axis in (0, 1)]
    offsets = scan_offsets(search_limit)
    # 1. the scan of both axes, both directions: one model call
    _prefetch_lines([(line, [0.0] + [d * q for q in offsets for d in (1.0, -1.0)]) for line in lines])
    found = {(axis, d): _brackets(lines[axis], d, search_limit) for axis in (0, 1) for d in (1.0, -1.0)}
    # 2. the crossings on the affine pieces, confirmed in a second call
    brackets = [br for pair in found.values() for br in pair if br is not None]
    for br in brackets:
        br.guess = _guess(br)
    _prefetch_lines([(line, [br.guess for br in brackets if br.line is line]) for line in lines])
    resolved = {id(br): _resolve(br) for br in brackets}
    axes = []
    for axis in (0, 1):
        c = float(a0[axis])
        sides = {}
        for d in (1.0, -1.0):
            entry, exit_ = found[(axis, d)]
            e = resolved[id(entry)] if entry is not None else ((0.0, -1) if _g_min(lines[axis], 0.0) > 0
                                                               else (math.nan, -1))
            x = resolved[id(exit_)] if exit_ is not None else ((d * math.inf, -1) if not math.isnan(e[0])
                                                               else (math.nan, -1))
            sides[d] = (e, x)
        (e_up, x_up), (e_dn, x_dn) = sides[1.0], sides[-1.0]
        if e_up[0] == 0.0 and e_dn[0] == 0.0:                     # admissible at the measurement
            axes.append(AxisEnvelope(c + x_dn[0], c + x_up[0], x_dn[1], x_up[1]))
            continue
        candidates = [(d, sides[d]) for d in (1.0, -1.0) if not math.isnan(sides[d][0][0])]
        if not candidates:
            axes.append(UNKNOWN_AXIS)
            continue
        d, (e, x) = min(candidates, key=lambda item: abs(item[1][0][0]))
        if d > 0:
            axes.append(AxisEnvelope(c + e[0], c + x[0], e[1], x[1]))
        else:
            axes.append(AxisEnvelope(c + x[0], c + e[0], x[1], e[1]))
    edge = int(np.argmin(lines[0].at(0.0)[0]))
    return AccelerationEnvelope(x=axes[0], y=axes[1], measured=a0, level=level, min_edge=edge,
                                slope_x=_slope(lines[0], edge), slope_y=_slope(lines[1], edge))


def _slope(line: _Line, edge: int) -> float:
    """d g_edge / d a_axis at the measured acceleration (m per m/s^2), from the nearest probe
    on the positive side (exact on an affine segment)."""
    return float((line.at(FINE_STEP)[0][edge] - line.at(0.0)[0][edge]) / FINE_STEP)


EnvelopeFunction = Callable[[RoverModel, ModelInput, float], AccelerationEnvelope]


def cycle_envelope(model: RoverModel, inp: ModelInput, level: float, out: ModelOutput) -> AccelerationEnvelope:
    """The envelope of one known cycle (the node's and the batch evaluation's): all NaN when the
    model refuses one of the probed accelerations."""
    try:
        with np.errstate(all="ignore"):
            return acceleration_envelope(model, inp, level, out=out)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        return unknown_envelope(level)
