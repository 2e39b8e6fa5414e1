"""d(margin_min_per_weight)/d(joint) for the eight reconfigurable joints, exact (complex step).

The margin is the model's (physical convention): the minimum over the support polygon's edges
of the applied load's moment about the edge (model/support.py), per weight. It is piecewise
smooth; this module differentiates the ACTIVE edge (ModelOutput.margin_min_edge, a
support.PAIR_NAMES name), holding the support (the wheels that may carry load) fixed, and gives
the derivative of every other edge of the support beside it (`edge_jacobian`).

What moves with a joint (the issue's definition):
* the kinematic attitude (ModelInput.attitude None): the rest pose on the cycle's terrain
  (model/rest_pose.py) follows the configuration;
* the IMU attitude: the measured attitude plus the change the rest pose predicts between the
  current and the varied configuration (added to the heading-free roll and pitch);
* joint rates and accelerations, platform rates and acceleration stay as measured.

How (exact to rounding, no step-size error):
* the rest pose by the implicit function theorem: with the touching triple T (the three wheels
  of least clearance), G_k = H_k(roll, pitch; q) + z - h_k = 0 for k in T, so
  d(roll, pitch, z)/dq = -[dG/d(roll, pitch, z)]^-1 dG/dq; dG/d(roll, pitch) from
  rest_pose._heights' analytic derivatives, dG/dq by the complex step;
* the edge moments by the complex step (Squire and Trapp 1998): f'(x) = Im f(x + i h) / h with
  h = 1e-30 through the model's own numpy stages (rover_model.applied_loads_soa, kinematics,
  dynamics, support._edge_margins), one complex sample per joint.
Four wheels touching (a support switch of the rest pose) or an edge tie (two edges at the
minimum) are points where the margin has no derivative: the one-sided value of the active
triple/edge is given and `at_switch` says so.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from rover_stability.model import contact as ct
from rover_stability.model import frames as fr
from rover_stability.model import rest_pose as rp
from rover_stability.model import support as sp
from rover_stability.model.attitude import HINT_NO_CONTACT, remove_heading_thesis, rotate_about_vertical_thesis
from rover_stability.model.dynamics import Convention
from rover_stability.model.kinematics import attitude_rotation_soa, surface_normals_soa
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel, applied_loads_soa

#: The reconfigurable joints (frames.RECONFIGURABLE_JOINTS: frames.JOINTS without the wheels' spin).
RECONFIGURABLE_JOINTS: tuple[str, ...] = fr.RECONFIGURABLE_JOINTS
#: Their columns in frames.JOINTS.
RECONFIGURABLE_COLUMNS: np.ndarray = np.arange(8)
#: The complex step (rad): far below rounding, so Im f(x + i h) / h is f'(x) to rounding.
COMPLEX_STEP = 1e-30
#: Clearance (m) below which the rest pose's fourth wheel also touches (a support switch).
SWITCH_CLEARANCE = 1e-9
#: Two edges closer than this (m, per weight) to the minimum: a tie of edges (a switch).
EDGE_TIE = 1e-9

#: Thesis-leg joint layout (rover_model's): _LEG_JOINTS[leg, k] = column of frames.JOINTS.
_LEG_JOINTS = fr.joints_to_thesis_legs(np.arange(12.0)).astype(np.intp)
#: support.PAIRS in the thesis's leg order (rover_model's table).
_THESIS_PAIRS = fr.PHYSICAL_TO_THESIS[sp.PAIRS]


@dataclass(frozen=True)
class MarginSensitivity:
    """The sensitivity of one cycle's margin.

    joint_names: RECONFIGURABLE_JOINTS. derivative: (8,) d margin_min_per_weight / d joint (m/rad)
    of the active edge. active_edge: its name (support.PAIR_NAMES, e.g. "rf-rr"; "" when invalid).
    edge_margin: (6,) every pair's margin per weight (m, support.PAIRS order, NaN where not an
    edge); edge_jacobian: (6, 8) their derivatives (m/rad, NaN rows where not an edge).
    attitude_jacobian: (2, 8) d(roll, pitch)/d joint (rad/rad, REP 103) of the rest pose.
    valid: False with `reason` when there is no derivative to give (NaN derivatives then).
    at_switch: a support or edge switch at this configuration (the derivative is one-sided)."""

    derivative: np.ndarray
    active_edge: str
    edge_margin: np.ndarray
    edge_jacobian: np.ndarray
    attitude_jacobian: np.ndarray
    valid: bool
    reason: str = ""
    at_switch: bool = False
    joint_names: tuple[str, ...] = RECONFIGURABLE_JOINTS


@dataclass(frozen=True)
class SensitivityBatch:
    """`MarginSensitivity` of N samples, as arrays: derivative (N, 8) m/rad (NaN where not valid),
    active_pair (N,) uint8 (support.PAIRS index, NO_EDGE when none), edge_margin (N, 6) m,
    edge_jacobian (N, 6, 8) m/rad, attitude_jacobian (N, 2, 8), valid (N,) bool, reason (N,)
    texts ("" when valid), at_switch (N,) bool."""

    derivative: np.ndarray
    active_pair: np.ndarray
    edge_margin: np.ndarray
    edge_jacobian: np.ndarray
    attitude_jacobian: np.ndarray
    valid: np.ndarray
    reason: list[str]
    at_switch: np.ndarray

    def __len__(self) -> int:
        return int(self.derivative.shape[0])

    def sample(self, i: int) -> MarginSensitivity:
        """Sample i as a MarginSensitivity."""
        pair = int(self.active_pair[i])
        return MarginSensitivity(derivative=self.derivative[i].copy(),
                                 active_edge=sp.pair_name(pair) if self.valid[i] else "",
                                 edge_margin=self.edge_margin[i].copy(), edge_jacobian=self.edge_jacobian[i].copy(),
                                 attitude_jacobian=self.attitude_jacobian[i].copy(), valid=bool(self.valid[i]),
                                 reason=self.reason[i], at_switch=bool(self.at_switch[i]))


def _legs(x: np.ndarray) -> np.ndarray:
    """Joints (N, 12) in frames.JOINTS order -> per thesis leg, sample-last (4, 4, N)."""
    return x.T.take(_LEG_JOINTS, axis=0)


def _wheels(x: np.ndarray) -> np.ndarray:
    """Per-wheel values (N, 4) physical -> thesis order, sample-last (4, N)."""
    return np.asarray(x).T.take(fr.PHYSICAL_TO_THESIS, axis=0)


def _directions(q: np.ndarray) -> np.ndarray:
    """The complex joints (8 N, 12) of joints q (N, 12): sample s, direction j at row 8 s + j is
    q_s + i h e_j for the reconfigurable joint j."""
    q = np.asarray(q, float).reshape(-1, 12)
    qc = np.repeat(q, 8, axis=0).astype(complex)
    qc[np.arange(qc.shape[0]), np.tile(RECONFIGURABLE_COLUMNS, q.shape[0])] += 1j * COMPLEX_STEP
    return qc


def _repeat8(inp: ModelInput) -> ModelInput:
    """Each sample of `inp` eight times (the rows of `_directions`)."""
    kw: dict[str, Any] = {f.name: (None if getattr(inp, f.name) is None else np.repeat(getattr(inp, f.name), 8, axis=0))
                          for f in fields(inp)}
    return ModelInput(**kw)


def rest_pose_jacobian(model: RoverModel, inp: ModelInput, out: ModelOutput | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rest pose of N samples and its derivative by the reconfigurable joints: [roll, pitch]
    (N, 2) (rad, REP 103), d(roll, pitch)/dq (N, 2, 8) and whether four wheels touch (N,) (a
    support switch). With `out`, the model's output of a kinematic-attitude input, its attitude
    and contact points are the rest pose (not solved again). Raises rest_pose.AttitudeError when
    a sample has no rest pose."""
    p = model.params
    q = np.asarray(inp.joint_position, float)
    n = q.shape[0]
    h = _wheels(inp.ground_height)
    bz = _wheels(inp.slope_longitudinal)
    if out is not None and inp.attitude is None:
        roll, pitch = (np.array(out.attitude[:, i], float) for i in (0, 1))
        clearance = _wheels(rp.contact_clearance(out.contact_points[..., 2], inp.ground_height))
    else:
        roll, pitch, _, clearance = rp._rest_pose(rp._LegGeometry(p, _legs(q), bz), h, _wheels(inp.contact_hint))
    order = np.argsort(clearance, axis=0, kind="stable")                  # (4, N)
    triple = np.sort(order[:3], axis=0)                                   # the touching wheels (3, N)
    switch = np.take_along_axis(clearance, order[3:], axis=0)[0] < SWITCH_CLEARANCE
    # dG/dq by the complex step through the legs' geometry (one complex sample per joint)
    every = rp._LegGeometry(p, _legs(_directions(q)), np.repeat(bz, 8, axis=1)).take(np.arange(4)[None])
    idx = np.repeat(triple.T, 8, axis=0)[None]                            # (1, 8 N, 3)
    tri = rp._Contacts(*(np.take_along_axis(a, idx, axis=2) for a in (every.b, every.v1, every.v2)))
    r8, p8 = np.repeat(roll, 8), np.repeat(pitch, 8)
    pts, dpts = tri.at(p8)                                                # (3, 8 N, 3)
    H, Hr, Hp = rp._heights(pts, dpts, r8, p8)                            # (8 N, 3)
    dG_dq = (H.imag / COMPLEX_STEP).reshape(n, 8, 3).transpose(0, 2, 1)   # (N, 3 wheels, 8 joints)
    J = np.stack([Hr.real[::8], Hp.real[::8], np.ones((n, 3))], axis=-1)  # dG / d(roll, pitch, z) (N, 3, 3)
    d = -np.linalg.solve(J, dG_dq)                                        # (N, 3, 8): roll, pitch, z
    return np.column_stack([roll, pitch]), d[:, :2], switch


def edge_margins_complex(model: RoverModel, inp: ModelInput, joints: np.ndarray, attitude: np.ndarray,
                         heading: np.ndarray | None) -> np.ndarray:
    """Edge margins (6, K) (N*m, support.PAIRS order, NaN where not an edge) of the K samples of
    `inp` at (complex) joints (K, 12), heading-free REP attitudes (K, 2) [roll, pitch] and
    headings (K,) (rad, the rotation that takes the input's vectors into the heading frame; None
    for none): the model's stages as RoverModel._evaluate_rows runs them, its support (the
    hints: NO_CONTACT wheels out), rates and accelerations held."""
    p = model.params
    k = joints.shape[0]
    att_rep = np.zeros((k, 3), dtype=np.result_type(attitude, float))
    att_rep[:, :2] = attitude
    att = att_rep.T.take(fr.REP_ATTITUDE_TO_THESIS, axis=0)               # thesis [psi, phi, theta] (3, K)
    A = attitude_rotation_soa(att.T)

    def vector(v: np.ndarray | None) -> np.ndarray | None:
        return None if v is None else rotate_about_vertical_thesis(
            np.asarray(v, float).T.take(fr.REP_AXES_TO_THESIS, axis=0), heading)

    zeros = np.zeros((3, k))
    w0, wd0, a0 = vector(inp.angular_velocity), vector(inp.angular_acceleration), vector(inp.linear_acceleration)
    bz, by = _wheels(inp.slope_longitudinal), _wheels(inp.slope_lateral)
    _, o, _, _, S = applied_loads_soa(p, model.convention, _legs(joints), _legs(np.asarray(inp.joint_velocity, float)),
                                      _legs(np.asarray(inp.joint_acceleration, float)), bz, att, A,
                                      zeros if w0 is None else w0, zeros if wd0 is None else wd0, a0)
    F, M = S[:, 3], S[:, 0] + S[:, 1] + S[:, 2]
    contact = o[:, :, 4]
    nu = ct._Geo(contact.real, surface_normals_soa(bz, by), F.real, M.real).nu
    allowed = _wheels(inp.contact_hint) != HINT_NO_CONTACT
    return np.asarray(sp._edge_margins(contact, nu, F, M, allowed, _THESIS_PAIRS))


def _heading(inp: ModelInput) -> np.ndarray | None:
    """The heading (N,) rad the model removes from the IMU attitudes (None for none)."""
    assert inp.attitude is not None
    att = np.asarray(inp.attitude, float).T.take(fr.REP_ATTITUDE_TO_THESIS, axis=0)
    return remove_heading_thesis(att)[2]


def _odometry_heading(model: RoverModel, inp: ModelInput, joints: np.ndarray, pitch: np.ndarray
                      ) -> np.ndarray | None:
    """The heading (K,) the model removes from the kinematic attitude of the K samples of `inp`
    at joints (K, 12) and rest pitches (K,) (complex): minus the odometry yaw
    (rest_pose.odometry_yaw; None when it is 0)."""
    q = _legs(joints)
    geo = rp._LegGeometry(model.params, q, _wheels(inp.slope_longitudinal))
    yaw = rp.odometry_yaw(model.params, geo, q, _wheels(inp.contact_hint), pitch)
    return None if yaw is None or not np.any(yaw.real) else -yaw


def _heading_free_tilt(inp: ModelInput) -> np.ndarray:
    """The IMU attitudes' heading-free [roll, pitch] (N, 2) (REP 103), as the model computes with them."""
    assert inp.attitude is not None
    att = np.asarray(inp.attitude, float).T.take(fr.REP_ATTITUDE_TO_THESIS, axis=0)
    tilt = remove_heading_thesis(att)[0]
    return np.column_stack([tilt[1], tilt[2]])


#: Samples per block of `margin_sensitivities` (8 complex samples each).
BLOCK = 128


def margin_sensitivities(model: RoverModel, inp: ModelInput, out: ModelOutput) -> SensitivityBatch:
    """The sensitivities of N samples' margins (`inp` the input the model ran on, `out` its
    output). Never raises: a sample it cannot differentiate is not valid, with the reason."""
    n = len(inp)
    parts = [_block(model, _rows(inp, slice(i, i + BLOCK)), out, slice(i, i + BLOCK)) for i in range(0, n, BLOCK)]
    return parts[0] if len(parts) == 1 else _concatenate(parts)


def _concatenate(parts: list[SensitivityBatch]) -> SensitivityBatch:
    """Batches of consecutive samples -> one."""
    kw: dict[str, Any] = {f.name: (sum((getattr(b, f.name) for b in parts), []) if f.name == "reason"
                                   else np.concatenate([getattr(b, f.name) for b in parts]))
                          for f in fields(SensitivityBatch)}
    return SensitivityBatch(**kw)


def _rows(inp: ModelInput, rows: slice) -> ModelInput:
    kw: dict[str, Any] = {f.name: (None if getattr(inp, f.name) is None else getattr(inp, f.name)[rows])
                          for f in fields(inp)}
    return ModelInput(**kw)


def _block(model: RoverModel, inp: ModelInput, out: ModelOutput, rows: slice) -> SensitivityBatch:
    """margin_sensitivities of the samples `rows` of `out` (inp: those samples)."""
    n = len(inp)
    pair = np.asarray(out.margin_min_edge[rows], np.uint8)
    reasons = [""] * n
    if model.convention != Convention.PHYSICAL:
        return _invalid_batch(n, pair, f"the sensitivity is of the physical convention's edge margin, "
                                       f"not {model.convention!r}")
    try:
        with np.errstate(all="ignore"):
            tilt0, d_tilt, switch = rest_pose_jacobian(model, inp, out.sample(rows.start) if n == 1 else
                                                       _output_rows(out, rows))
            joints = _directions(inp.joint_position)
            rep = _repeat8(inp)
            if inp.attitude is None:
                pitch_c = np.repeat(tilt0[:, 1], 8) + 1j * COMPLEX_STEP * d_tilt[:, 1].reshape(-1)
                tilt, heading = tilt0, _odometry_heading(model, rep, joints, pitch_c)
            else:
                tilt, heading = _heading_free_tilt(inp), _heading(rep)
            att_c = np.repeat(tilt, 8, axis=0) + 1j * COMPLEX_STEP * d_tilt.transpose(0, 2, 1).reshape(-1, 2)
            edges = edge_margins_complex(model, rep, joints, att_c, heading)          # (6, 8 N)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        if n == 1:
            return _invalid_batch(1, pair, str(exc) or type(exc).__name__)
        # one sample's failure (e.g. no rest pose) must not cost the others theirs
        parts = [_block(model, _rows(inp, slice(i, i + 1)), out, slice(rows.start + i, rows.start + i + 1))
                 for i in range(n)]
        return _concatenate(parts)
    weight = model.params.weight
    jac = (edges.imag / COMPLEX_STEP / weight).reshape(6, n, 8).transpose(1, 0, 2)   # (N, 6, 8)
    values = (edges.real[:, ::8] / weight).T                                        # (N, 6)
    jac = np.where(np.isnan(values)[:, :, None], np.nan, jac)
    no_edge = pair == sp.NO_EDGE
    safe = np.where(no_edge, 0, pair).astype(np.intp)
    derivative = jac[np.arange(n), safe]
    active_value = values[np.arange(n), safe]
    tie = (np.where(np.isnan(values), np.inf, values) <= active_value[:, None] + EDGE_TIE).sum(axis=1) > 1
    tipping = np.asarray(out.tipping[rows]) & (np.asarray(out.margin_min[rows]) == 0.0)
    valid = ~no_edge & ~tipping & np.isfinite(derivative).all(axis=1)
    for i in np.flatnonzero(~valid).tolist():
        reasons[i] = ("no support edge (fewer than two wheels may carry load)" if no_edge[i]
                      else "tipping: the margin is held at 0" if tipping[i]
                      else "non-finite derivative (degenerate geometry)")
    derivative[~valid] = np.nan
    return SensitivityBatch(derivative=derivative, active_pair=pair, edge_margin=values, edge_jacobian=jac,
                            attitude_jacobian=d_tilt, valid=valid, reason=reasons, at_switch=switch | tie)


def _output_rows(out: ModelOutput, rows: slice) -> ModelOutput:
    """The samples `rows` of a model output."""
    kw: dict[str, Any] = {f.name: (getattr(out, f.name) if f.name in ("weight", "convention")
                                   else getattr(out, f.name)[rows]) for f in fields(out)}
    return ModelOutput(**kw)


def _invalid_batch(n: int, pair: np.ndarray, reason: str) -> SensitivityBatch:
    """N samples without derivatives (NaN), all with the reason."""
    return SensitivityBatch(derivative=np.full((n, 8), np.nan), active_pair=pair, edge_margin=np.full((n, 6), np.nan),
                            edge_jacobian=np.full((n, 6, 8), np.nan), attitude_jacobian=np.full((n, 2, 8), np.nan),
                            valid=np.zeros(n, bool), reason=[reason] * n, at_switch=np.zeros(n, bool))


def margin_sensitivity(model: RoverModel, inp: ModelInput, out: ModelOutput) -> MarginSensitivity:
    """The sensitivity of a one-sample input's margin (`inp` the input the model ran on, `out`
    its output; margin_sensitivities of one sample). Never raises."""
    return margin_sensitivities(model, inp, out).sample(0)


def margin_of(model: RoverModel, inp: ModelInput) -> float:
    """margin_min_per_weight (m) of a one-sample input by RoverModel.step (NaN if refused)."""
    try:
        with np.errstate(all="ignore"):
            return float(model.step(inp).margin_min_per_weight[0])
    except (ValueError, ArithmeticError):
        return math.nan
