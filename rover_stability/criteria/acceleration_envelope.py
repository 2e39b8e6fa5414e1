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
edge moment are affine in a. Between two changes of the contact set a model evaluation at s and
one at s + h (the probe, PROBE_STEP) give the whole line of every margin and normal force, and
the crossings of the level follow in closed form. Support changes inside the range:
* a supporting wheel's normal force is affine too, so the first one to reach zero ends the
  segment, and the walk continues from there with a new linearisation;
* a wheel regaining contact is not predictable from the forces: the contact flags at every
  segment end are compared with the segment's, and a difference is located by bisection on the
  flags (to BREAK_TOLERANCE, 1e-9 m/s^2);
* a jump or curvature of the margins that the flags do not show (the current model's
  fallbacks for two or fewer supporting wheels, the thesis convention's case logic) is caught
  by a midpoint check of every segment (a shorter segment, down to marching by the probe) and,
  at the end, by a grid of VERIFY_STEP over the walked range (one batched model call);
* a crossing the segment lines predict is confirmed on the model, and where the margin jumps
  across the level it is bracketed (regula falsi with bisection steps) to 1e-10 m/s^2; the
  reported bound is on the admissible side.
Every bound thus is a crossing of the model's own margin_min_per_weight (tested against
bisection on RoverModel.step to 1e-6 m/s^2). Searches end at ``search_limit`` (SEARCH_LIMIT,
50 m/s^2 from a0): beyond it a bound is reported as unbounded (+-inf).

Cost (Conf_0 on flat ground, the numba kernel, this 2-core VM under load): 8 batched
RoverModel.evaluate calls of 1-40 samples, 3-9 ms per cycle in all.

acceleration_of(model, inp, out): the measured acceleration vector the model used, also when
ModelInput.linear_acceleration is None (the thesis's a4 theta4'' of the front wheels along the
platform's forward axis).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from rover_stability.model import frames as fr
from rover_stability.model.attitude import kinematic_attitude
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel

#: Axes of the envelope: index into the linear acceleration (x forward, y left).
AXES = ("x", "y")
#: First probe step of a linearisation (m/s^2).
PROBE_STEP = 0.5
#: Searches end this far from the measured acceleration (m/s^2): beyond, a bound is +-inf.
SEARCH_LIMIT = 50.0
#: Accuracy of the reported bounds on the margin per weight (m) and of a located contact change
#: (m/s^2).
MARGIN_TOLERANCE = 1e-12
BREAK_TOLERANCE = 1e-9
#: A midpoint farther than this (m, per m/s^2 of segment) from its segment's line is a break.
AFFINE_TOLERANCE = 1e-9
_MAX_SEGMENTS = 400
#: Longest segment taken on one linearisation (m/s^2): a jump or curvature that neither the
#: contact flags nor the midpoint check reveal is caught at the next segment start.
MAX_SEGMENT = 10.0
#: Grid of the final check of every walk (m/s^2) and its largest number of points.
VERIFY_STEP = 0.25
VERIFY_POINTS = 120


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
    """Name of an edge index of the envelope ("" for -1)."""
    return fr.EDGES[edge] if 0 <= edge < len(fr.EDGES) else ""


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rx(roll) Ry(pitch) Rz(yaw) (REP 103, the model's attitude convention)."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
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

    def _inputs(self, points: list[float]) -> ModelInput:
        a = np.repeat(self.a0[None, :], len(points), axis=0)
        a[:, self.axis] += np.asarray(points)
        n = len(points)
        kw = {f: (None if getattr(self.inp, f) is None else np.repeat(getattr(self.inp, f), n, axis=0))
              for f in ("joint_position", "joint_velocity", "joint_acceleration", "ground_height",
                        "slope_longitudinal", "slope_lateral", "contact_hint", "attitude", "angular_velocity",
                        "angular_acceleration")}
        return ModelInput(**kw, linear_acceleration=a)

    def prefetch(self, points: list[float]) -> None:
        """Evaluate the points not yet cached in one batch."""
        todo = sorted({float(p) for p in points if math.isfinite(p) and float(p) not in self._cache})
        if not todo:
            return
        with np.errstate(all="ignore"):
            out = self.model.evaluate(self._inputs(todo))
        self.evaluations += 1
        for i, p in enumerate(todo):
            self._cache[p] = (np.asarray(out.margin_per_weight[i], dtype=float) - self.level,
                              np.asarray(out.normal_force[i], dtype=float), np.asarray(out.in_contact[i], dtype=bool))

    def at(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(g_e per edge (m), normal forces (N), in-contact flags) at a0 + s e_axis."""
        hit = self._cache.get(s)
        if hit is not None:
            return hit
        self.prefetch([s])
        return self._cache[s]

    def evaluated(self) -> list[float]:
        return list(self._cache)


def _first_flag_change(line: _Line, s0: float, s1: float, flags: np.ndarray) -> float:
    """The last s between s0 (contact flags `flags`) and s1 (other flags) that still has
    `flags`, by bisection to BREAK_TOLERANCE."""
    a, b = s0, s1
    while abs(b - a) > BREAK_TOLERANCE:
        m = 0.5 * (a + b)
        if np.array_equal(line.at(m)[2], flags):
            a = m
        else:
            b = m
    return a


def _g_min(line: _Line, s: float) -> float:
    return float(np.min(line.at(s)[0]))


def _crossing(line: _Line, s_a: float, s_b: float) -> float:
    """The s between s_a and s_b where g = min_e g_e changes sign (g(s_a), g(s_b) of opposite
    signs), by the Illinois variant of regula falsi with bisection steps: converges to the
    crossing also where g jumps. Returns the point on the admissible side (g > 0) within
    1e-10 m/s^2 of the crossing, or the root itself when |g| <= MARGIN_TOLERANCE."""
    ga, gb = _g_min(line, s_a), _g_min(line, s_b)
    side = 0
    for _ in range(200):
        if abs(s_b - s_a) <= 1e-10:
            break
        m = s_b - gb * (s_b - s_a) / (gb - ga) if gb != ga else 0.5 * (s_a + s_b)
        if not (min(s_a, s_b) < m < max(s_a, s_b)) or side == 3:
            m, side = 0.5 * (s_a + s_b), 0
        gm = _g_min(line, m)
        if abs(gm) <= MARGIN_TOLERANCE and gm > 0:
            return m
        if (gm > 0) == (ga > 0):
            s_a, ga = m, gm
            gb *= 0.5 if side == -1 else 1.0
            side = -1 if side != -1 else 3
        else:
            s_b, gb = m, gm
            ga *= 0.5 if side == 1 else 1.0
            side = 1 if side != 1 else 3
    return s_a if ga > 0 else s_b


def _event(line: _Line, s: float, c: float, rising: bool) -> float | None:
    """Confirm a crossing predicted at c on the segment from s (g(s) < 0 when rising, > 0 when
    falling): c itself when |g(c)| <= MARGIN_TOLERANCE, the bracketed crossing when g(c) is
    already past it, None when g(c) has not crossed yet (the segment is not affine there)."""
    gc = _g_min(line, c)
    if abs(gc) <= MARGIN_TOLERANCE and gc > 0:
        return c
    if rising and abs(gc) <= MARGIN_TOLERANCE:
        # on the level (to rounding): the admissible side is the next 1e-10 m/s^2
        beyond = c + math.copysign(1e-10, c - s)
        return beyond if _g_min(line, beyond) > 0 else None
    if (gc > 0) == rising:
        return _crossing(line, s, c)
    return None


def _affine_up_to(line: _Line, s: float, direction: float, t: float, g_s: np.ndarray, dg: np.ndarray,
                  flags: np.ndarray) -> bool:
    """True when the margins at the middle of [s, s + direction t] lie on the segment's lines
    (to AFFINE_TOLERANCE) with the segment's contact flags: no break the flags do not show
    (the current model's one-wheel fallbacks have jumps at fixed contact flags)."""
    if t <= 4 * BREAK_TOLERANCE:
        return True
    g_m, _, f_m = line.at(s + direction * 0.5 * t)
    return bool(np.array_equal(f_m, flags)
                and np.max(np.abs(g_m - (g_s + dg * 0.5 * t))) <= AFFINE_TOLERANCE * (1.0 + 0.5 * t))


def _walk(line: _Line, direction: float, limit: float) -> tuple[float, int, float, int]:
    """Walk from s = 0 in `direction` (+1/-1) over the affine segments of the margins.

    Returns (entry, entry_edge, exit, exit_edge) as signed offsets s from a0: where g > 0
    begins (0 when g(0) > 0; NaN, -1 when never within `limit`) and the first s after it where
    g falls to 0 (+-inf, -1 when never within `limit`)."""
    s = 0.0
    inside = bool(np.all(line.at(0.0)[0] > 0))
    entry, entry_edge = (0.0, -1) if inside else (math.nan, -1)
    prev = 0.0
    for _ in range(_MAX_SEGMENTS):
        g_s, n_s, f_s = line.at(s)
        if s != prev and (bool(np.all(g_s > 0)) != inside):
            # g jumped across the level at a contact change: the crossing lies in [prev, s]
            c = s if abs(float(np.min(g_s))) <= MARGIN_TOLERANCE else _crossing(line, prev, s)
            if not inside:
                entry, entry_edge, inside = c, int(np.argmin(line.at(prev)[0])), True
            else:
                return entry, entry_edge, c, int(np.argmin(g_s))
        prev = s
        # linearise on the segment that starts at s: a probe with the segment's contact flags
        # (checked against s itself at the start, against a half-way probe after a contact change)
        h = PROBE_STEP
        while True:
            p = s + direction * h
            gp, n_p, fp = line.at(p)
            ref = f_s if s == 0.0 else line.at(s + direction * h * 0.5)[2]
            if np.array_equal(fp, ref) or h <= 8 * BREAK_TOLERANCE:
                break
            h *= 0.125
        dg, dn = (gp - g_s) / h, (n_p - n_s) / h
        # the segment ends where the first supporting wheel's normal force reaches zero
        t_end = max(min(limit - abs(s), MAX_SEGMENT), h)
        for w in range(len(n_s)):
            if fp[w] and dn[w] < 0:
                t_end = min(t_end, max(h, -float(n_s[w]) / float(dn[w])))
        march = False
        while True:
            # admissible part of the segment: t in [lo, hi] with g_e + dg_e t > 0 for every edge
            lo, hi, lo_edge, hi_edge = 0.0, t_end, -1, -1
            for e in range(len(g_s)):
                t = -float(g_s[e]) / float(dg[e]) if dg[e] != 0 else math.nan
                if dg[e] > 0 and t > lo:
                    lo, lo_edge = t, e
                elif dg[e] < 0 and t < hi:
                    hi, hi_edge = t, e
                elif dg[e] == 0 and g_s[e] <= 0:
                    lo, lo_edge = math.inf, e
            # the first event on the segment (entry, exit or its end) must lie on its lines
            event = lo if (not inside and lo <= hi) else (hi if inside and hi_edge >= 0 else t_end)
            event = min(event, t_end)
            if _affine_up_to(line, s, direction, event, g_s, dg, fp) and (
                    event >= limit - abs(s) - 1e-9 or np.array_equal(line.at(s + direction * event)[2], fp)
                    or event == t_end):
                break
            if event <= h:
                march = True                      # not affine even over the probe: step by it
                break
            t_end = 0.5 * event                   # a break in between: a shorter segment
        if march:
            # the margins are not affine here (the current model's fallbacks): bracket on the probe
            g_p = float(np.min(gp))
            if not inside and g_p > 0:
                entry, entry_edge, inside = _crossing(line, s, p), int(np.argmin(g_s)), True
            elif inside and g_p <= 0:
                return entry, entry_edge, _crossing(line, s, p), int(np.argmin(gp))
            if abs(p) >= limit - 1e-9:
                break
            s = p
            continue
        if not inside and lo <= hi and lo < t_end + 1e-15:
            c = _event(line, s, s + direction * lo, rising=True) if lo_edge >= 0 else s
            if c is None:                                # not affine up to there: go on from it
                s = s + direction * max(lo, 1e-10)
                continue
            entry, entry_edge, inside = c, lo_edge, True
        if inside and hi_edge >= 0 and hi < t_end:
            start = entry if abs(entry) > abs(s) else s
            c = _event(line, start, s + direction * hi, rising=False)
            if c is not None:
                return entry, entry_edge, c, int(np.argmin(line.at(c + direction * 1e-10)[0]))
            s = s + direction * hi
            continue
        s_end = s + direction * t_end
        if abs(s_end) >= limit - 1e-9:
            if np.array_equal(line.at(s_end)[2], fp):
                break                                    # no change up to the search limit
            s_end = _first_flag_change(line, p, s_end, fp)   # a wheel regained contact on the way
        s = s_end
    if not inside:
        return math.nan, -1, math.nan, -1
    return entry, entry_edge, direction * math.inf, -1


def _verified(line: _Line, direction: float, found: tuple[float, int, float, int],
              limit: float) -> tuple[float, int, float, int]:
    """The walk's result checked on a grid of VERIFY_STEP from its start to its end (one batched
    model call): where the margins jump or curve without a contact change the lines cannot show
    (the current model's fallbacks), the first grid point on the wrong side gives the bracket of
    the true crossing."""
    entry, entry_edge, exit_, _ = found
    start = 0.0
    end = exit_ if math.isfinite(exit_) else direction * limit
    n = min(int(abs(end - start) / VERIFY_STEP), VERIFY_POINTS)
    if n < 1:
        return found
    grid = [start + direction * abs(end - start) * k / (n + 1) for k in range(1, n + 1)]
    line.prefetch(grid)
    inside = bool(np.all(line.at(0.0)[0] > 0))
    prev = 0.0
    for q in grid:
        g = _g_min(line, q)
        if not inside and math.isnan(entry) and g > 0:
            # an admissible interval the walk did not see
            c = _crossing(line, prev, q)
            return _walk_from(line, direction, limit, c, int(np.argmin(line.at(prev)[0])))
        if (inside or (not math.isnan(entry) and abs(q) > abs(entry))) and g <= 0:
            return entry, entry_edge, _crossing(line, prev, q), int(np.argmin(line.at(q)[0]))
        prev = q
    return found


def _walk_from(line: _Line, direction: float, limit: float, entry: float, entry_edge: int) -> tuple[float, int, float, int]:
    """The exit after an entry found by the verification grid (grid steps, bracketed)."""
    n = min(int((limit - abs(entry)) / VERIFY_STEP), VERIFY_POINTS)
    grid = [entry + direction * VERIFY_STEP * k for k in range(1, n + 1)]
    line.prefetch(grid)
    prev = entry
    for q in grid:
        if _g_min(line, q) <= 0:
            return entry, entry_edge, _crossing(line, prev, q), int(np.argmin(line.at(q)[0]))
        prev = q
    return entry, entry_edge, direction * math.inf, -1


def axis_envelope(model: RoverModel, inp: ModelInput, a0: np.ndarray, axis: int, level: float, *,
                  search_limit: float = SEARCH_LIMIT) -> tuple[AxisEnvelope, _Line]:
    """The envelope along one axis (index 0 x, 1 y) around a0 (see the module docstring)."""
    line = _Line(model, inp, np.asarray(a0, dtype=float), axis, level)
    c = float(a0[axis])
    _prefetch_single_segment(line, search_limit)
    inside = bool(np.all(line.at(0.0)[0] > 0))
    up = _verified(line, +1.0, _walk(line, +1.0, search_limit), search_limit)
    down = _verified(line, -1.0, _walk(line, -1.0, search_limit), search_limit)
    if inside:
        return AxisEnvelope(c + down[2], c + up[2], down[3], up[3]), line
    # outside: the nearest admissible interval along the axis
    candidates = [w for w in (up, down) if not math.isnan(w[0])]
    if not candidates:
        return AxisEnvelope(math.nan, math.nan, -1, -1), line
    entry, entry_edge, exit_, exit_edge = min(candidates, key=lambda w: abs(w[0]))
    if entry >= 0:
        return AxisEnvelope(c + entry, c + exit_, entry_edge, exit_edge), line
    return AxisEnvelope(c + exit_, c + entry, exit_edge, entry_edge), line


def _prefetch_single_segment(line: _Line, limit: float) -> None:
    """Batch the evaluations a walk on one affine segment needs: the two probes, then for each
    direction its predicted crossing and the midpoint check (two RoverModel.evaluate calls)."""
    line.prefetch([0.0, PROBE_STEP, -PROBE_STEP])
    g0, n0, f0 = line.at(0.0)
    points: list[float] = []
    for direction in (1.0, -1.0):
        gp, n_p, fp = line.at(direction * PROBE_STEP)
        if not np.array_equal(fp, f0):
            continue
        dg, dn = (gp - g0) / PROBE_STEP, (n_p - n0) / PROBE_STEP
        t = min(limit, MAX_SEGMENT)
        for w in range(len(n0)):
            if fp[w] and dn[w] < 0:
                t = min(t, -float(n0[w]) / float(dn[w]))
        inside = bool(np.all(g0 > 0))
        for e in range(len(g0)):
            if dg[e] != 0:
                te = -float(g0[e]) / float(dg[e])
                if te > 0 and ((inside and dg[e] < 0) or (not inside and dg[e] > 0)):
                    t = min(t, te)
        points += [direction * t, direction * 0.5 * t]
    line.prefetch(points)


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
    x, line_x = axis_envelope(model, inp, a0, 0, level, search_limit=search_limit)
    y, line_y = axis_envelope(model, inp, a0, 1, level, search_limit=search_limit)
    edge = int(np.argmin(line_x.at(0.0)[0]))
    return AccelerationEnvelope(x=x, y=y, measured=a0, level=level, min_edge=edge,
                                slope_x=_slope(line_x, edge), slope_y=_slope(line_y, edge))


def _slope(line: _Line, edge: int) -> float:
    """d g_edge / d a_axis at the measured acceleration (m per m/s^2), from the nearest probe
    on the positive side (exact on an affine segment)."""
    h = min((s for s in line.evaluated() if s > 0), default=PROBE_STEP)
    return float((line.at(h)[0][edge] - line.at(0.0)[0][edge]) / h)


EnvelopeFunction = Callable[[RoverModel, ModelInput, float], AccelerationEnvelope]
