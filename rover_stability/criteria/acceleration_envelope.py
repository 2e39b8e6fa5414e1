"""The admissible acceleration envelope: how far the platform's linear acceleration may move along
x (forward/back) and along y (left/right), the other components as measured, before the minimum
margin per weight reaches the alarm level (pure numpy, no ROS).

Definition. For one model input with platform acceleration a0 (m/s^2; ModelInput's frame: the
gravity-aligned frame turned with the platform's heading, REP 103 axes), and an axis k in
{x, y}, let g(s) = margin_min_per_weight(a0 + s e_k) - level (m), the model's own minimum margin
(ModelOutput.margin_min_per_weight). The envelope along k is the interval [lo, hi] of
accelerations a_k with g > 0 that contains a0_k:

* hi = a0_k + s_hi, s_hi the first s > 0 with g(s) <= 0 (+inf when none within `search_limit`
  m/s^2 of the measurement), limited by the edge whose margin reaches the level there
  (``edge_hi``); lo likewise towards negative s.
* When the measured state itself is not admissible (g(0) <= 0, the monitor is in ALARM), the
  interval is the admissible one nearest to a0_k along the axis (the accelerations the rover
  must be brought to); lo > a0_k or hi < a0_k then shows the direction. With no admissible
  acceleration along the axis within `search_limit`, both are NaN (and the edges -1).

Physical convention: closed form, no model call. The joint state, the attitude and therefore the
contact points p_w, the surface normals, the support polygon (the wheels not hinted NO_CONTACT)
and the centre of mass c do not depend on the platform's linear acceleration; the applied load
does, affinely: every link's acceleration is a + (terms of the joint and angular rates), so with
the inertial sign s_i (-1 physical) F(a) = F(a0) + s_i m (a - a0) and M(a) = M(a0) + s_i m c x
(a - a0) (m the total mass; checked against the model in test_acceleration_envelope). Hence
1. every edge margin m_ab = (M - p_a x F) . e (support.py) is affine in a; its slope is the
   edge margin of the load's derivative (support.edge_margins of (s_i m e_k, s_i m c x e_k));
2. the model's margin is min over the edges, and at most 0 while tipping (no non-negative
   normal-force distribution balances the load: margins.is_tipping). The support plane's balance
   A N = b (contact.balance_equations) has A fixed and b affine in a (b is linear in F, M). Its
   solutions are N0 + t v (N0 = A^T (A A^T)^-1 b the minimum-norm one, v spanning the null space
   of A: the rule N = max(0, ...) of the minimum-norm non-negative forces walks t along v as
   wheels unload). A non-negative solution exists, with four carrying wheels, exactly when
   N0_i |v_j| + N0_j |v_i| >= 0 for every pair with v_i v_j < 0 (the largest lower bound on t
   does not exceed the smallest upper one) and N0_w >= 0 where v_w = 0; with three (one wheel w'
   hinted off, t fixed by N_w' = 0) when N0_w - N0_w' v_w / v_w' >= 0 on the other three. Each
   of these conditions is affine in a, so the support changes (a wheel unloading, the load
   leaving the forces' cone) are closed-form roots too;
3. with fewer than three carrying wheels the margin is at most 0 at every acceleration.
So for a level >= 0 the admissible set along an axis is the intersection of half-lines, one
interval (L, U) per axis: its ends are the roots of the binding conditions (the first edge to
reach the level, or the onset of tipping), computed for n cycles at once (`envelope`): by the
compiled kernel model/envelope_kernel.py with the numba backend, else by the numpy formulation
here (`_conditions`, `_interval`: the kernel's test oracle). A bound limited by tipping is
named by the edge with the smallest margin there. Every bound is a crossing of the model's own
margin_min_per_weight (tested against bisection on RoverModel.step to 1e-6 m/s^2 on the suite's
random in-limit states and the thesis scenarios).

Thesis convention: its margins come from the listing's contact-case logic (normal forces of the
case, critical moments of the two-wheel edge solutions, each clamped at zero), affine only while
the case, the contact flags and the clamps stay the same; the case logic may jump. Its envelope
walks those pieces on the model (`_walk`): at each piece start one probe at +PROBE_STEP gives the
margins' and forces' lines, the piece's crossing of the level and its end (the first normal or
edge force to reach zero) follow in closed form, and one model call at the predicted point
confirms it (the same piece signature there; a crossing is bracketed by the model's margin
CONFIRM_STEP either side). A signature that changes before the predicted end is located by
bisection on the signature, a crossing not confirmed is narrowed on the model's margin to
CROSSING_TOLERANCE. The walks of all cycles, axes and directions run side by side (`_run`: one
model call per round for all of them). What this
cannot see: a piece that starts and ends between two probes with the same signature on both sides.
It costs milliseconds per cycle, so the pipeline computes the envelope in the physical convention
only (PipelineConfig.computes_envelope; docs/acceleration_envelope.md).

measured_acceleration: the measured acceleration vector the model used, also when
ModelInput.linear_acceleration is None (the thesis's a4 theta4'' of the front wheels along
the platform's forward axis).
"""
from __future__ import annotations

import functools
import math
from collections.abc import Callable, Generator
from dataclasses import dataclass, fields, replace
from typing import Any, NamedTuple

import numpy as np

from rover_stability.model import contact as ct
from rover_stability.model import frames as fr
from rover_stability.model import support as sp
from rover_stability.model.attitude import rotate_about_vertical
from rover_stability.model.dynamics import Convention, inertial_sign
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel
from rover_stability.model.support import PAIR_NAMES, pair_name

#: Axes of the envelope: index into the linear acceleration (x forward, y left).
AXES = ("x", "y")
#: Bounds farther than this from the measured acceleration (m/s^2) are reported as unbounded
#: (+-inf); an admissible interval that begins farther away counts as none (NaN).
SEARCH_LIMIT = 30.0
#: Thesis convention: a bracketed crossing is this narrow (m/s^2) ...
CROSSING_TOLERANCE = 1e-10
#: ... the probe that gives a piece's slopes lies this far from the piece's start (m/s^2) ...
PROBE_STEP = 1e-5
#: ... a predicted crossing is confirmed by two model calls this far either side (m/s^2) ...
CONFIRM_STEP = 1e-9
#: ... and a walk gives up (the rest of the direction narrowed on the margin) after this many pieces.
MAX_PIECES = 64
#: Two entries this close (m/s^2) count as equally near (the upward one is taken).
TIE_TOLERANCE = 1e-8
#: Points per batched model call when a thesis-convention bracket is narrowed down.
NARROW_POINTS = 24
#: A piece boundary where the margin stays on one side of the level is located to this (m/s^2),
#: SIGNATURE_POINTS points per round (the walk goes on from just beyond it).
SIGNATURE_TOLERANCE = 1e-5
SIGNATURE_POINTS = 8
#: |v_w| below this counts as zero in the null vector of the balance (contact._solve_general's).
NULL_TOLERANCE = 1e-12


@dataclass(frozen=True)
class AxisEnvelope:
    """The admissible interval [lo, hi] of one acceleration component (m/s^2) and the edges that
    bound it (index into support.PAIRS in the physical convention, into frames.EDGES in the
    thesis convention; -1 for an unbounded side or no interval)."""

    lo: float
    hi: float
    edge_lo: int
    edge_hi: int


@dataclass(frozen=True)
class AccelerationEnvelope:
    """The envelope of one sample: ``x`` and ``y`` (AxisEnvelope), the measured acceleration
    (3,) m/s^2 the ranges are around, the level they keep the margin above (m), and the slope of
    the minimum edge's margin per weight with respect to ax and ay at the measured acceleration
    (m per m/s^2; ``min_edge`` is that edge, -1 when the support has none)."""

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


@dataclass(frozen=True)
class EnvelopeArrays:
    """The envelopes of n cycles (`envelope`), the fields of AccelerationLimits.msg as arrays:
    ax_min, ax_max, ay_min, ay_max (n,) m/s^2 (+-inf unbounded, NaN none); their edges
    ax_min_edge ... ay_max_edge (n,) intp (AxisEnvelope's indices, -1 none; `edge_name`);
    measured (n, 3) m/s^2; level (m); min_edge (n,) intp; dmargin_dax, dmargin_day (n,) m per
    m/s^2 (the minimum edge's slopes at the measured acceleration)."""

    ax_min: np.ndarray
    ax_max: np.ndarray
    ay_min: np.ndarray
    ay_max: np.ndarray
    ax_min_edge: np.ndarray
    ax_max_edge: np.ndarray
    ay_min_edge: np.ndarray
    ay_max_edge: np.ndarray
    measured: np.ndarray
    level: float
    min_edge: np.ndarray
    dmargin_dax: np.ndarray
    dmargin_day: np.ndarray

    def __len__(self) -> int:
        return int(self.ax_min.shape[0])

    def cycle(self, i: int) -> AccelerationEnvelope:
        """Cycle i as an AccelerationEnvelope."""
        return AccelerationEnvelope(
            x=AxisEnvelope(float(self.ax_min[i]), float(self.ax_max[i]), int(self.ax_min_edge[i]),
                           int(self.ax_max_edge[i])),
            y=AxisEnvelope(float(self.ay_min[i]), float(self.ay_max[i]), int(self.ay_min_edge[i]),
                           int(self.ay_max_edge[i])),
            measured=self.measured[i].copy(), level=self.level, min_edge=int(self.min_edge[i]),
            slope_x=float(self.dmargin_dax[i]), slope_y=float(self.dmargin_day[i]))

    def cycles(self) -> list[AccelerationEnvelope]:
        return [self.cycle(i) for i in range(len(self))]

    @staticmethod
    def unknown(n: int, level: float = math.nan) -> EnvelopeArrays:
        """n cycles of unknown_envelope."""
        nan, none = np.full(n, math.nan), np.full(n, -1, np.intp)
        return EnvelopeArrays(nan, nan.copy(), nan.copy(), nan.copy(), none, none.copy(), none.copy(),
                              none.copy(), np.full((n, 3), math.nan), level, none.copy(), nan.copy(), nan.copy())


# --- the measured acceleration in the model's frame ---------------------------------------------
def _heading(out_attitude: np.ndarray) -> np.ndarray:
    """(n,) the heading psi (attitude.heading: R_h = Rz(psi) R) the model removed, from its output
    attitude (n, 3) [roll', pitch', yaw]: roll' and pitch' of R_h = Rx(roll') Ry(pitch'), yaw the
    given (or kinematic) one of R = Rx(roll) Ry(pitch) Rz(yaw) = Rz(-psi) R_h. R's first row gives
    (cos yaw, -sin yaw) proportional to (cos psi cos pitch' + sin psi sin roll' sin pitch',
    -sin psi cos roll'), so psi = atan2(-cos pitch' sin yaw, cos roll' cos yaw + sin roll'
    sin pitch' sin yaw) (test_acceleration_envelope checks it against attitude.heading)."""
    r, p, y = out_attitude[:, 0], out_attitude[:, 1], out_attitude[:, 2]
    return np.asarray(np.arctan2(-np.cos(p) * np.sin(y), np.cos(r) * np.cos(y) + np.sin(r) * np.sin(p) * np.sin(y)))


def measured_acceleration(model: RoverModel, inp: ModelInput, out: ModelOutput) -> np.ndarray:
    """(n, 3) the platform acceleration the model used (m/s^2, its heading frame): the given
    linear_acceleration turned by the heading; for linear_acceleration None the thesis's a4
    theta4'' (mean of the front wheels, left/right signs as in locomotion_DN.m) along the
    platform's forward axis Rx(roll) Ry(pitch) e_x, with the model's roll and pitch."""
    if inp.linear_acceleration is not None:
        return rotate_about_vertical(np.asarray(inp.linear_acceleration, dtype=float), _heading(out.attitude))
    a_fwd = _forward_acceleration(model, inp)
    roll, pitch = out.attitude[:, 0], out.attitude[:, 1]
    forward = np.stack([np.cos(pitch), np.sin(roll) * np.sin(pitch), -np.cos(roll) * np.sin(pitch)], axis=-1)
    return np.asarray(a_fwd[:, None] * forward)


def _forward_acceleration(model: RoverModel, inp: ModelInput) -> np.ndarray:
    """(n,) the thesis's a4 theta4'' (m/s^2): the mean of the front wheels' accelerations,
    left/right signs as in locomotion_DN.m (RoverModel's rule for linear_acceleration None)."""
    legs = fr.joints_to_thesis_legs(np.asarray(inp.joint_acceleration, dtype=float))      # (n, 4, 4)
    return np.asarray(model.params.a[3] * (legs[:, 0, 3] - legs[:, 2, 3]) / 2.0)


def heading_frame_input(model: RoverModel, inp: ModelInput, out: ModelOutput) -> ModelInput:
    """Sample 0 of `inp` restated in the frame the model computes in (gravity-aligned, turned with
    the platform's heading): attitude [roll, pitch, 0] from the model's output (its roll and
    pitch are already in that frame; the loads do not depend on the heading), and the platform
    acceleration the model used in that frame (:func:`measured_acceleration`). The model gives
    the same output on it (test_acceleration_envelope); its linear_acceleration x is forward,
    y left."""
    return heading_frame_inputs(model, inp.sample(0) if len(inp) != 1 else inp,
                                out.sample(0) if len(out) != 1 else out)


def heading_frame_inputs(model: RoverModel, inp: ModelInput, out: ModelOutput) -> ModelInput:
    """heading_frame_input of every sample (n): attitude [roll, pitch, 0] from the output, the
    measured acceleration, the angular rates turned by the heading."""
    psi = _heading(out.attitude)

    def turned(v: np.ndarray | None) -> np.ndarray | None:
        return None if v is None else rotate_about_vertical(np.asarray(v, dtype=float), psi)

    return replace(inp, attitude=np.column_stack([out.attitude[:, 0], out.attitude[:, 1], np.zeros(len(out))]),
                   linear_acceleration=measured_acceleration(model, inp, out),
                   angular_velocity=turned(inp.angular_velocity), angular_acceleration=turned(inp.angular_acceleration))


# --- the envelope of n cycles ---------------------------------------------------------------------
def envelope(model: RoverModel, inp: ModelInput, out: ModelOutput, level: float, *,
             search_limit: float = SEARCH_LIMIT) -> EnvelopeArrays:
    """The acceleration envelopes (module docstring) of n cycles: `inp` (n samples) and the
    model's output on it `out`, `level` (m, >= 0) the alarm level. Physical convention: closed
    form over all cycles at once, no model call; thesis convention: the piece walk per cycle on
    the model. A cycle whose values are not finite (or that the model refuses in the walk) gets
    NaN bounds (unknown_envelope); so does every cycle for a level that is not >= 0."""
    n = len(out)
    if n == 0 or not level >= 0.0:
        # (a negative level: the closed form's premises do not hold; level_alarm is >= 0)
        return EnvelopeArrays.unknown(n, level)
    if model.convention == Convention.THESIS:
        with np.errstate(all="ignore"):
            return _thesis_envelope(model, inp, out, level, search_limit)
    return _physical_envelope(model, inp, out, level, search_limit)


#: Columns of the physical convention's affine conditions: the six edges (support.PAIRS order),
#: the six wheel pairs of the four-wheel feasibility (contact._PAIR_A/_PAIR_B order), the four
#: wheels' conditions.
_N_EDGES = len(sp.PAIRS)
_FEASIBLE_PAIRS = np.array(np.triu_indices(4, 1)).T                            # (6, 2)
_N_CONDITIONS = _N_EDGES + len(_FEASIBLE_PAIRS) + 4


def _load_derivatives(model: RoverModel, out: ModelOutput) -> tuple[np.ndarray, np.ndarray]:
    """d(applied_force)/d a_k and d(applied_moment)/d a_k for k = x, y: (2, n, 3) each (N per
    m/s^2, N*m per m/s^2): s_i m e_k and s_i m c x e_k (module docstring)."""
    n = len(out)
    scale = inertial_sign(model.convention) * model.params.total_mass
    e = np.zeros((2, n, 3))
    e[0, :, 0] = 1.0
    e[1, :, 1] = 1.0
    return scale * e, scale * np.cross(out.centre_of_mass[None], e)


def _conditions(model: RoverModel, out: ModelOutput, level: float) -> tuple[np.ndarray, np.ndarray]:
    """The affine conditions of admissibility, each > 0 where admissible: values at the measured
    acceleration (n, C) and slopes (2, n, C) per m/s^2 along x and y (C = _N_CONDITIONS: edges
    in m, feasibility in N). Absent conditions are (1, 0); an impossible cycle (fewer than three
    carrying wheels, or a degenerate balance) gets one condition (-1, 0)."""
    n = len(out)
    dF, dM = _load_derivatives(model, out)
    value = np.ones((n, _N_CONDITIONS))
    slope = np.zeros((2, n, _N_CONDITIONS))
    support = np.asarray(out.support, dtype=bool)
    # 1. the edges: the model's margins, and the edge margins of the load's derivative
    edge = np.asarray(out.edge_margin_per_weight, dtype=float) - level
    is_edge = np.isfinite(edge)
    d_edge = sp.edge_margins(np.concatenate([out.contact_points] * 2), np.concatenate([out.surface_normals] * 2),
                             dF.reshape(-1, 3), dM.reshape(-1, 3), np.concatenate([support] * 2))
    d_edge = d_edge.reshape(2, n, _N_EDGES) / out.weight
    value[:, :_N_EDGES] = np.where(is_edge, edge, 1.0)
    slope[:, :, :_N_EDGES] = np.where(is_edge[None], d_edge, 0.0)
    # 2. feasibility of the balance A N = b (thesis axes, as the model solves it): b for the load
    #    at a0 and for its two derivatives (b is linear in F, M)
    axes = fr.REP_AXES_TO_THESIS
    p, nrm = out.contact_points[..., axes], out.surface_normals[..., axes]
    geo = ct.ContactGeometry(np.concatenate([p] * 3), np.concatenate([nrm] * 3),
                             np.concatenate([out.applied_force, dF[0], dF[1]])[:, axes],
                             np.concatenate([out.applied_moment, dM[0], dM[1]])[:, axes])
    try:
        A, b, _ = ct.balance_equations(geo)
    except ct.ContactError:
        A = np.full((3 * n, 3, 4), math.nan)
        b = np.full((3 * n, 3), math.nan)
    A = A[:n]                                                                   # (n, 3, 4)
    AAt = A @ A.transpose(0, 2, 1)
    with np.errstate(all="ignore"):
        y = np.linalg.solve(np.repeat(AAt[None], 3, axis=0).reshape(-1, 3, 3), b.reshape(3 * n, 3, 1))
    N0 = (np.repeat(A[None], 3, axis=0).reshape(-1, 3, 4).transpose(0, 2, 1) @ y)[..., 0].reshape(3, n, 4)
    minors = np.linalg.det(A[:, :, [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]].transpose(0, 2, 1, 3))
    v = minors * np.array([1.0, -1.0, 1.0, -1.0])
    v = v / np.sqrt((v * v).sum(axis=1, keepdims=True))                        # (n, 4)
    vzero = np.abs(v) <= NULL_TOLERANCE
    count = support.sum(axis=1)
    four = count == 4
    three = count == 3
    i, j = _FEASIBLE_PAIRS[:, 0], _FEASIBLE_PAIRS[:, 1]
    # four wheels: N0_i |v_j| + N0_j |v_i| >= 0 where v_i v_j < 0; N0_w >= 0 where v_w = 0
    opposite = four[:, None] & ~vzero[:, i] & ~vzero[:, j] & (v[:, i] * v[:, j] < 0)
    pair = N0[:, :, i] * np.abs(v[:, j]) + N0[:, :, j] * np.abs(v[:, i])        # (3, n, 6)
    # three wheels (w' hinted off, v_w' != 0): N0_w - N0_w' v_w / v_w' >= 0 on the others
    off = np.argmax(~support, axis=1)
    rows = np.arange(n)
    v_off = v[rows, off]
    ratio = np.divide(v, v_off[:, None], out=np.zeros_like(v), where=~vzero[rows, off][:, None])
    wheel = np.where(three[None, :, None], N0 - N0[:, rows, off][:, :, None] * ratio[None], N0)
    wheel_on = (four[:, None] & vzero) | (three[:, None] & support)
    c = slice(_N_EDGES, _N_EDGES + len(_FEASIBLE_PAIRS))
    value[:, c] = np.where(opposite, pair[0], 1.0)
    slope[:, :, c] = np.where(opposite[None], pair[1:], 0.0)
    w = slice(_N_EDGES + len(_FEASIBLE_PAIRS), _N_CONDITIONS)
    value[:, w] = np.where(wheel_on, wheel[0], 1.0)
    slope[:, :, w] = np.where(wheel_on[None], wheel[1:], 0.0)
    impossible = ((count < 3) | (three & vzero[rows, off]) | ~np.isfinite(value).all(axis=1)
                  | ~np.isfinite(slope).all(axis=(0, 2)))
    value[impossible] = 1.0
    slope[:, impossible] = 0.0
    value[impossible, 0] = -1.0
    return value, slope


def _physical_envelope(model: RoverModel, inp: ModelInput, out: ModelOutput, level: float,
                       limit: float) -> EnvelopeArrays:
    """The physical convention's closed form (module docstring) for n cycles: compiled
    (model/envelope_kernel.py) with the model's numba backend, else in numpy (`_offsets`, the
    kernel's test oracle)."""
    if model.backend != "numba":
        with np.errstate(all="ignore"):
            return _numpy_physical_envelope(model, inp, out, level, limit)
    values, edges = _physical_rows(model, inp, out, level, limit)
    return EnvelopeRows(values, edges, level).arrays()


@functools.cache
def _envelope_rows() -> Callable[..., None]:
    """model/envelope_kernel.envelope_rows, imported at its first use (numba loads only then)."""
    from rover_stability.model.envelope_kernel import envelope_rows
    return envelope_rows


def _physical_rows(model: RoverModel, inp: ModelInput, out: ModelOutput, level: float,
                   limit: float) -> tuple[np.ndarray, np.ndarray]:
    """The compiled closed form (model/envelope_kernel.envelope_rows) of n cycles: its values
    (n, 9) and edges (n, 5) int64 (ax_min, ax_max, ay_min, ay_max, the measured acceleration (3),
    dmargin_dax, dmargin_day; the four bounds' edges and the minimum edge)."""
    return _model_rows(model, inp, _c(out.contact_points), _c(out.surface_normals), _c(out.applied_force),
                       _c(out.applied_moment), _c(out.centre_of_mass), _c(out.edge_margin_per_weight),
                       _c(out.support, np.bool_), _c(out.attitude), float(out.weight), level, limit)


def _model_rows(model: RoverModel, inp: ModelInput, p: np.ndarray, nrm: np.ndarray, F: np.ndarray, M: np.ndarray,
                com: np.ndarray, edge_mpw: np.ndarray, support: np.ndarray, attitude: np.ndarray, weight: float,
                level: float, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """`_physical_rows` on the output's arrays as the kernel takes them."""
    n = p.shape[0]
    values, edges = np.empty((n, 9)), np.empty((n, 5), np.int64)
    la = inp.linear_acceleration
    has_la = la is not None
    a_fwd = _NO_VALUES if has_la else np.ascontiguousarray(_forward_acceleration(model, inp))
    _envelope_rows()(p, nrm, F, M, com, edge_mpw, support, attitude, _NO_VECTORS if la is None else _c(la), a_fwd,
                     has_la, weight, float(inertial_sign(model.convention) * model.params.total_mass), float(level),
                     float(limit), NULL_TOLERANCE, values, edges)
    return values, edges


class EnvelopeRows(NamedTuple):
    """The envelopes of n cycles as the compiled closed form writes them (`_physical_rows`):
    values (n, 9) ax_min, ax_max, ay_min, ay_max, the measured acceleration (3), dmargin_dax,
    dmargin_day; edges (n, 5) int64 the four bounds' edges and the minimum edge; the level (m).
    :meth:`cycle` gives one cycle's AccelerationEnvelope without the n-cycle arrays (the node's),
    :meth:`arrays` all of them as EnvelopeArrays (evaluate's): the same values."""

    values: np.ndarray
    edges: np.ndarray
    level: float

    def cycle(self, i: int) -> AccelerationEnvelope:
        """Cycle i as an AccelerationEnvelope (EnvelopeArrays.cycle's values)."""
        v, e = self.values[i], self.edges[i].tolist()
        values = v.tolist()
        return AccelerationEnvelope(AxisEnvelope(values[0], values[1], e[0], e[1]),
                                    AxisEnvelope(values[2], values[3], e[2], e[3]), v[4:7].copy(), self.level, e[4],
                                    values[7], values[8])

    def arrays(self) -> EnvelopeArrays:
        """Every cycle as EnvelopeArrays (views of the rows)."""
        values, e = self.values, self.edges.astype(np.intp)
        return EnvelopeArrays(
            ax_min=values[:, 0], ax_max=values[:, 1], ay_min=values[:, 2], ay_max=values[:, 3],
            ax_min_edge=e[:, 0], ax_max_edge=e[:, 1], ay_min_edge=e[:, 2], ay_max_edge=e[:, 3],
            measured=values[:, 4:7], level=self.level, min_edge=e[:, 4], dmargin_dax=values[:, 7],
            dmargin_day=values[:, 8])

    @staticmethod
    def of(env: EnvelopeArrays) -> EnvelopeRows:
        """EnvelopeArrays (`envelope`'s other branches) as rows."""
        values = np.column_stack([env.ax_min, env.ax_max, env.ay_min, env.ay_max, env.measured, env.dmargin_dax,
                                  env.dmargin_day]).reshape(len(env), 9)
        edges = np.column_stack([env.ax_min_edge, env.ax_max_edge, env.ay_min_edge, env.ay_max_edge,
                                 env.min_edge]).astype(np.int64).reshape(len(env), 5)
        return EnvelopeRows(values, edges, env.level)


#: Stand-ins for the kernel's absent inputs (never read).
_NO_VECTORS = np.zeros((1, 3))
_NO_VALUES = np.zeros(1)


def _c(a: np.ndarray, dtype: Any = np.float64) -> np.ndarray:
    """`a` as a C-contiguous, writeable array of `dtype` (numba compiles once per array type: a
    strided or read-only array would compile the kernel again)."""
    if type(a) is np.ndarray and a.dtype == dtype:
        flags = a.flags
        if flags.c_contiguous and flags.writeable:
            return a
    a = np.ascontiguousarray(a, dtype=dtype)
    return a if a.flags.writeable else a.copy()


def _numpy_physical_envelope(model: RoverModel, inp: ModelInput, out: ModelOutput, level: float,
                             limit: float) -> EnvelopeArrays:
    """_physical_envelope in numpy (the numpy backend, and the compiled kernel's test oracle)."""
    n = len(out)
    a0 = measured_acceleration(model, inp, out)
    lo, hi, edge_lo, edge_hi, min_edge, slope_min = _offsets(model, out, level, limit)
    bad = ~np.isfinite(a0).all(axis=1)
    a0 = np.where(bad[:, None], math.nan, a0)
    none = np.full(n, -1, np.intp)
    return EnvelopeArrays(
        ax_min=a0[:, 0] + lo[:, 0], ax_max=a0[:, 0] + hi[:, 0], ay_min=a0[:, 1] + lo[:, 1],
        ay_max=a0[:, 1] + hi[:, 1],
        ax_min_edge=np.where(bad, none, edge_lo[:, 0]), ax_max_edge=np.where(bad, none, edge_hi[:, 0]),
        ay_min_edge=np.where(bad, none, edge_lo[:, 1]), ay_max_edge=np.where(bad, none, edge_hi[:, 1]),
        measured=a0, level=level, min_edge=np.where(bad, none, min_edge),
        dmargin_dax=np.where(bad, math.nan, slope_min[:, 0]), dmargin_day=np.where(bad, math.nan, slope_min[:, 1]))


_Offsets = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _offsets(model: RoverModel, out: ModelOutput, level: float, limit: float) -> _Offsets:
    """The physical convention's envelope of n cycles as offsets from the measured acceleration
    (numpy): lo, hi (n, 2) m/s^2 per axis x, y; edge_lo, edge_hi (n, 2) (support.PAIRS index, -1
    none); min_edge (n,); slope_min (n, 2) the minimum edge's slopes (m per m/s^2)."""
    n = len(out)
    value, slope = _conditions(model, out, level)
    edge = np.asarray(out.edge_margin_per_weight, dtype=float) - level
    is_edge = np.isfinite(edge)
    any_edge = is_edge.any(axis=1)
    min_edge = np.where(any_edge, np.argmin(np.where(is_edge, edge, np.inf), axis=1), -1)
    rows = np.arange(n)
    lo, hi, slope_min = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
    edge_lo, edge_hi = np.empty((n, 2), np.intp), np.empty((n, 2), np.intp)
    for k in range(2):
        slope_min[:, k] = np.where(any_edge, slope[k, rows, np.maximum(min_edge, 0)], math.nan)
        lo[:, k], hi[:, k], edge_lo[:, k], edge_hi[:, k] = _interval(value, slope[k], edge, slope[k, :, :_N_EDGES],
                                                                     limit)
    return lo, hi, edge_lo, edge_hi, min_edge, slope_min


def _interval(value: np.ndarray, slope: np.ndarray, edge: np.ndarray, edge_slope: np.ndarray,
              limit: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The admissible interval (L, U) of offsets s (m/s^2) where every condition value + slope s
    > 0 (value, slope (n, C)), and the edges bounding it (an edge condition's pair; for a
    feasibility condition the edge (n, 6 edge values and slopes) with the smallest margin there).
    Returns (lo, hi, edge_lo, edge_hi) offsets (n,) following the module docstring: the interval
    when it contains 0 or lies within `limit`, +-inf for an end beyond `limit`, NaN without one."""
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -value / slope
    rising, falling = slope > 0.0, slope < 0.0
    dead = ((slope == 0.0) & (value <= 0.0)).any(axis=1)
    lower_all = np.where(rising, root, -np.inf)
    upper_all = np.where(falling, root, np.inf)
    at_lo, at_hi = np.argmax(lower_all, axis=1), np.argmin(upper_all, axis=1)
    rows = np.arange(value.shape[0])
    lower, upper = lower_all[rows, at_lo], upper_all[rows, at_hi]
    empty = dead | ~(lower < upper) | (lower >= limit) | (upper <= -limit)
    lo = np.where(empty, math.nan, np.where(lower <= -limit, -math.inf, lower))
    hi = np.where(empty, math.nan, np.where(upper >= limit, math.inf, upper))

    def named(at: np.ndarray, s: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            by_value = np.argmin(np.where(np.isfinite(edge), edge + edge_slope * s[:, None], np.inf), axis=1)
        name = np.where(at < _N_EDGES, at, by_value)
        return np.where(np.isfinite(s), name, -1)

    return lo, hi, named(at_lo, lo), named(at_hi, hi)


# --- the thesis convention: the piece walk on the model -------------------------------------------
#: What a walk asks for before it goes on: points (line, offset) to evaluate on the model.
_Request = list[tuple["_Line", float]]
_Walk = Generator[_Request, None, Any]


class _Lines:
    """The cycles whose axes are walked (thesis convention): their inputs in the model's heading
    frame (n samples) and measured accelerations a0 (n, 3); `evaluate` runs the model at points
    a0[i] + s e_axis of any of them in one call."""

    def __init__(self, model: RoverModel, turned: ModelInput, a0: np.ndarray, level: float) -> None:
        self.model, self.a0, self.level = model, a0, level
        self.fields = {f.name: getattr(turned, f.name) for f in fields(ModelInput) if f.name != "linear_acceleration"}

    def evaluate(self, points: list[tuple[_Line, float]]) -> None:
        """Evaluate the points (line, offset) and keep the values in each line's cache."""
        rows = np.array([line.cycle for line, _ in points], dtype=np.intp)
        a = self.a0[rows]
        a[np.arange(len(points)), [line.axis for line, _ in points]] += np.array([s for _, s in points])
        kw: dict[str, Any] = {name: None if v is None else v[rows] for name, v in self.fields.items()}
        self.store(points, self.model.evaluate(ModelInput(**kw, linear_acceleration=a)))

    def store(self, points: list[tuple[_Line, float]], out: ModelOutput) -> None:
        """Keep sample j of `out` as the values at points[j] (line, offset)."""
        g = out.margin_per_weight - self.level
        forces = np.concatenate([out.normal_force, out.critical_normal_forces.reshape(len(points), 16)], axis=1)
        sig = np.concatenate([out.in_contact.astype(np.uint8), out.contact_case[:, None].astype(np.uint8),
                              (forces[:, 4:] > 0.0).astype(np.uint8)], axis=1)
        g_min = (out.margin_min_per_weight - self.level).tolist()
        for j, (line, s) in enumerate(points):
            line.cache[s] = (g[j], forces[j], sig[j].tobytes(), g_min[j])


class _Line:
    """The model along one axis of one cycle (thesis convention): per evaluated offset s the
    edges' margins per weight minus the level (4,), the forces whose zeros end a piece (normal
    forces and the edges' two-wheel forces, (20,)), the piece signature (contact case, contact
    flags, the two-wheel forces' signs) and margin_min_per_weight minus the level. The walks ask
    for offsets (`_Request`) and `_run` evaluates the requests of all walks in one model call."""

    def __init__(self, lines: _Lines, cycle: int, axis: int) -> None:
        self.lines, self.cycle, self.axis = lines, cycle, axis
        self.cache: dict[float, tuple[np.ndarray, np.ndarray, bytes, float]] = {}

    def at(self, s: float) -> tuple[np.ndarray, np.ndarray, bytes, float]:
        """(edge margins - level (4,), forces (20,), signature, margin_min - level) at a0 + s e_axis
        (evaluated by `_run` before the walk asks)."""
        return self.cache[float(s)]

    def inside(self, s: float) -> bool:
        return self.at(s)[3] > 0.0


def _run(walks: list[_Walk]) -> list[Any]:
    """Run the walks side by side (`_parallel`), every round's requests of all of them in one
    model call (they are independent: each sample's output depends on that sample only); returns
    their results."""
    merged = _parallel(walks)
    try:
        request = next(merged)
        while True:
            todo: dict[tuple[int, float], tuple[_Line, float]] = {}
            for line, s in request:
                s = float(s)
                if s not in line.cache:
                    todo[(id(line), s)] = (line, s)
            if todo:
                points = list(todo.values())
                points[0][0].lines.evaluate(points)
            request = merged.send(None)
    except StopIteration as stop:
        return list(stop.value)


def _parallel(walks: list[_Walk]) -> _Walk:
    """A walk made of several run side by side (their requests merged per round); returns their
    results."""
    results: list[Any] = [None] * len(walks)
    pending: dict[int, _Request] = {}
    for k, walk in enumerate(walks):
        try:
            pending[k] = next(walk)
        except StopIteration as stop:
            results[k] = stop.value
    while pending:
        yield [point for request in pending.values() for point in request]
        advanced: dict[int, _Request] = {}
        for k in pending:
            try:
                advanced[k] = walks[k].send(None)
            except StopIteration as stop:
                results[k] = stop.value
        pending = advanced
    return results


def _narrow(line: _Line, a: float, b: float, keeps: Callable[[float], bool],
            pt: Callable[[float], float], *, tolerance: float = CROSSING_TOLERANCE,
            points_per_round: int = NARROW_POINTS) -> Generator[_Request, None, tuple[float, float]]:
    """[a, b] narrowed around the first change of `keeps` (true at a, false at b) to `tolerance`,
    `points_per_round` points per round; `pt` maps a point of [a, b] to the offset along the
    line."""
    while abs(b - a) > tolerance:
        k_max = points_per_round
        points = [a + (b - a) * k / (k_max + 1) for k in range(1, k_max + 1)]
        yield [(line, pt(q)) for q in points]
        prev = a
        for q in points:
            if not keeps(q):
                b = q
                break
            prev = q
        a = prev
    return a, b


def _piece_crossing(g: np.ndarray, k: np.ndarray, inside: bool) -> float:
    """The first offset t > 0 where min_e (g_e + k_e t) changes sign from its sign at 0 (inf when
    it does not on this line): leaving (inside) the first falling edge's root; entering, the
    last root of the edges at or below zero when all of them rise and no other edge has fallen
    to zero by then."""
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -g / k
    if inside:
        falling = k < 0.0
        return float(root[falling].min()) if falling.any() else math.inf
    low = g <= 0.0
    if not (k[low] > 0.0).all():
        return math.inf
    t = float(root[low].max())
    return t if bool((g + k * t >= 0.0).all()) else math.inf


def _walk(line: _Line, direction: float, start: float, limit: float
          ) -> Generator[_Request, None, tuple[float, float] | None]:
    """The first change of admissibility along `direction` beyond offset `start` (direction *
    offset is the change of a_axis), as (inner, outer) offsets (inner on start's side), within
    `limit`; None when there is none."""
    def pt(t: float) -> float:
        return direction * t

    def admissible_as_start(q: float) -> bool:
        return line.inside(pt(q)) == inside0

    yield [(line, pt(start))]
    inside0 = line.inside(pt(start))
    s = start
    for _ in range(MAX_PIECES):
        if s >= limit:
            return None
        g, f, sig, _ = line.at(pt(s))
        probe = min(s + PROBE_STEP, limit)
        yield [(line, pt(probe))]
        g1, f1, sig1, _ = line.at(pt(probe))
        if not admissible_as_start(probe):
            return (yield from _narrow(line, s, probe, admissible_as_start, pt))
        if sig1 != sig:
            s = probe
            continue
        h = probe - s
        k, df = (g1 - g) / h, (f1 - f) / h
        cross = s + _piece_crossing(g, k, inside0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ends = np.where((f > 0.0) & (df < 0.0), s - f / df, math.inf)
        end = max(float(ends.min()), probe)
        t = min(cross, end, limit)
        if t == cross:
            yield [(line, pt(t))]
            if line.at(pt(t))[2] == sig:
                # the line through s and t: exact on the piece, and over a long baseline
                again = s + _piece_crossing(g, (line.at(pt(t))[0] - g) / (t - s), inside0) if t > s else t
                t = again if math.isfinite(again) else t
                before, after = max(t - CONFIRM_STEP, s), t + CONFIRM_STEP
                yield [(line, pt(before)), (line, pt(after))]
                if not admissible_as_start(after):
                    if admissible_as_start(before):
                        return before, after
                    return (yield from _narrow(line, s, before, admissible_as_start, pt))
                # not there yet (rounding in the piece's line): walk on from just beyond
                s = after
                continue
        else:
            # a piece end (a force reaching zero) or the search limit: look either side of it
            before, after = max(t - CONFIRM_STEP, s), min(t + CONFIRM_STEP, limit)
            yield [(line, pt(before)), (line, pt(after))]
            if line.at(pt(before))[2] == sig:
                if not admissible_as_start(before):
                    return (yield from _narrow(line, s, before, admissible_as_start, pt))
                if not admissible_as_start(after):
                    return before, after
                if t >= limit:
                    return None
                s = after
                continue
            t = before
        # the signature changed before t: find where, then walk on from there
        a, b = yield from _narrow(line, s, t, functools.partial(_same_piece, line, pt, sig), pt,
                                  tolerance=SIGNATURE_TOLERANCE, points_per_round=SIGNATURE_POINTS)
        if not admissible_as_start(a):
            return (yield from _narrow(line, s, a, admissible_as_start, pt))
        if not admissible_as_start(b):
            # the margin jumps where the piece changes (the case logic): bracketed by [a, b]
            return (yield from _narrow(line, a, b, admissible_as_start, pt, points_per_round=SIGNATURE_POINTS))
        s = b
    return (yield from _scan(line, s, limit, admissible_as_start, pt))


def _same_piece(line: _Line, pt: Callable[[float], float], sig: bytes, q: float) -> bool:
    """Whether the point q of a walk has the piece signature `sig`."""
    return line.at(pt(q))[2] == sig


def _scan(line: _Line, a: float, b: float, keeps: Callable[[float], bool], pt: Callable[[float], float]
          ) -> Generator[_Request, None, tuple[float, float] | None]:
    """A change of `keeps` in [a, b] found by a scan of NARROW_POINTS points and narrowed (the
    walk's last resort); None when the scan sees none."""
    points = [a + (b - a) * k / NARROW_POINTS for k in range(1, NARROW_POINTS + 1)]
    yield [(line, pt(q)) for q in points]
    prev = a
    for q in points:
        if not keeps(q):
            return (yield from _narrow(line, prev, q, keeps, pt))
        prev = q
    return None


def _thesis_axis(line: _Line, limit: float) -> Generator[_Request, None, tuple[float, float, int, int]]:
    """(lo, hi, edge_lo, edge_hi) offsets of one axis (thesis convention): both directions walked
    side by side, then, outside the level, on from the nearer entry."""
    def edge_at(s: float) -> int:
        return int(np.argmin(line.at(s)[0]))

    yield [(line, 0.0)]
    up, down = yield from _parallel([_walk(line, 1.0, 0.0, limit), _walk(line, -1.0, 0.0, limit)])
    if line.inside(0.0):
        hi, e_hi = (math.inf, -1) if up is None else (up[0], edge_at(up[1]))
        lo, e_lo = (-math.inf, -1) if down is None else (-down[0], edge_at(-down[1]))
        return lo, hi, e_lo, e_hi
    if up is None and down is None:
        return math.nan, math.nan, -1, -1
    # the nearer entry; within TIE_TOLERANCE of each other (a symmetric state) the one upwards
    d = 1.0 if down is None or (up is not None and up[1] <= down[1] + TIE_TOLERANCE) else -1.0
    outside, inner = up if d > 0 else down
    exit_ = yield from _walk(line, d, inner, limit)
    near, e_near = d * inner, edge_at(d * outside)
    far, e_far = (d * math.inf, -1) if exit_ is None else (d * exit_[0], edge_at(d * exit_[1]))
    return (near, far, e_near, e_far) if d > 0 else (far, near, e_far, e_near)


def _thesis_cycle(lines: list[_Line], limit: float) -> Generator[_Request, None, tuple[Any, ...]]:
    """Both axes of one cycle side by side, then the minimum edge's slopes (the first piece's)."""
    axes = yield from _parallel([_thesis_axis(line, limit) for line in lines])
    yield [(line, PROBE_STEP) for line in lines]
    g0 = lines[0].at(0.0)[0]
    edge = int(np.argmin(g0))
    slopes = [float((line.at(PROBE_STEP)[0][edge] - g0[edge]) / PROBE_STEP) for line in lines]
    return axes, edge, slopes


def _thesis_envelope(model: RoverModel, inp: ModelInput, out: ModelOutput, level: float,
                     limit: float) -> EnvelopeArrays:
    """The thesis convention's envelope: the piece walks of all cycles side by side (one model
    call per round for all of them); a batch the model refuses in a walk is walked cycle by
    cycle, and a cycle it refuses gets NaN."""
    n = len(out)
    env = EnvelopeArrays.unknown(n, level)
    turned = heading_frame_inputs(model, inp, out)
    a0 = np.asarray(turned.linear_acceleration)
    good = [i for i in range(n) if np.isfinite(a0[i]).all()]

    lines = _Lines(model, turned, a0, level)

    def lines_of(i: int) -> list[_Line]:
        """The two axes of cycle i; at offset 0 the model's own output on the cycle."""
        pair = [_Line(lines, i, axis) for axis in (0, 1)]
        one = out.sample(i) if n > 1 else out
        lines.store([(pair[0], 0.0)], one)
        pair[1].cache[0.0] = pair[0].cache[0.0]
        return pair

    try:
        done = _run([_thesis_cycle(lines_of(i), limit) for i in good])
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        done = []
        for i in good:
            try:
                done.extend(_run([_thesis_cycle(lines_of(i), limit)]))
            except (ValueError, ArithmeticError, np.linalg.LinAlgError):
                done.append(None)
    for i, result in zip(good, done):
        if result is None:
            continue
        axes, edge, slopes = result
        for k, (name, (lo, hi, e_lo, e_hi)) in enumerate(zip(AXES, axes)):
            getattr(env, f"a{name}_min")[i], getattr(env, f"a{name}_max")[i] = a0[i, k] + lo, a0[i, k] + hi
            getattr(env, f"a{name}_min_edge")[i], getattr(env, f"a{name}_max_edge")[i] = e_lo, e_hi
        env.measured[i] = a0[i]
        env.min_edge[i] = edge
        env.dmargin_dax[i], env.dmargin_day[i] = slopes
    return env


# --- one cycle ------------------------------------------------------------------------------------
def acceleration_envelope(model: RoverModel, inp: ModelInput, level: float, *, out: ModelOutput | None = None,
                          search_limit: float = SEARCH_LIMIT) -> AccelerationEnvelope:
    """The acceleration envelope of a one-sample input (`envelope` of one cycle). `out` is the
    model's output on `inp` when already computed. Raises what RoverModel.step raises on bad
    input."""
    one = inp if len(inp) == 1 else inp.sample(0)
    if out is None:
        with np.errstate(all="ignore"):
            out = model.step(one)
    one_out = out if len(out) == 1 else out.sample(0)
    return envelope_rows(model, one, one_out, level, search_limit=search_limit).cycle(0)


def envelope_rows(model: RoverModel, inp: ModelInput, out: ModelOutput, level: float, *,
                  search_limit: float = SEARCH_LIMIT) -> EnvelopeRows:
    """`envelope` of n cycles as EnvelopeRows: the compiled closed form's rows directly (the
    numba backend, physical convention: no n-cycle arrays for the node's one cycle), else
    `envelope`'s arrays as rows. Raises what `envelope` raises."""
    if model.backend == "numba" and model.convention != Convention.THESIS and level >= 0.0 and len(out):
        values, edges = _physical_rows(model, inp, out, level, search_limit)
        return EnvelopeRows(values, edges, level)
    return EnvelopeRows.of(envelope(model, inp, out, level, search_limit=search_limit))


def model_envelope_rows(model: RoverModel, inp: ModelInput, out: ModelOutput, level: float) -> EnvelopeRows:
    """`cycle_envelopes` of `model`'s own output on `inp` (the known cycles' stages,
    pipeline/known_cycles.py): with the numba backend its arrays go to the compiled closed form
    without the argument conversions (RoverModel's output arrays are C-contiguous and writable of
    the kernel's dtypes); otherwise cycle_envelopes. All NaN when it cannot be computed."""
    if model.backend == "numba" and model.convention != Convention.THESIS and level >= 0.0 and len(out):
        values, edges = _model_rows(model, inp, out.contact_points, out.surface_normals, out.applied_force,
                                    out.applied_moment, out.centre_of_mass, out.edge_margin_per_weight, out.support,
                                    out.attitude, out.weight, level, SEARCH_LIMIT)
        return EnvelopeRows(values, edges, level)
    return cycle_envelopes(model, inp, level, out)


#: The errors that make an envelope unknown (the model's refusals in the thesis convention's walk).
ENVELOPE_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError)


def cycle_envelopes(model: RoverModel, inp: ModelInput, level: float, out: ModelOutput) -> EnvelopeRows:
    """The envelopes of k known cycles (the node's one, evaluate's recording): all NaN when they
    cannot be computed."""
    try:
        return envelope_rows(model, inp, out, level)
    except ENVELOPE_ERRORS:
        return EnvelopeRows.of(EnvelopeArrays.unknown(len(out), level))


def cycle_envelope(model: RoverModel, inp: ModelInput, level: float, out: ModelOutput) -> AccelerationEnvelope:
    """The envelope of one known cycle: all NaN when it cannot be computed."""
    try:
        return acceleration_envelope(model, inp, level, out=out)
    except ENVELOPE_ERRORS:
        return unknown_envelope(level)
