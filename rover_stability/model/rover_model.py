"""The rover stability model: one sample (`RoverModel.step`) or N samples (`RoverModel.evaluate`).

Everything in and out of this module uses REP 103 axes (x forward, y left, z up) in a
gravity-aligned frame at the platform centre, physical wheel labels (order RF, RR, LF, LR),
edges FRONT, REAR, LEFT, RIGHT, and the product's joint order (frames.JOINTS). Inside, the model
follows the thesis in its own frames; frames.py holds the mapping.
"""
from __future__ import annotations

import copy
import enum
import functools
import operator
import os
import types
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, Optional

import numpy as np

from rover_stability.model import contact as ct
from rover_stability.model import dynamics as dyn
from rover_stability.model import frames as fr
from rover_stability.model import kinematics as kin
from rover_stability.model import margins as stab
from rover_stability.model import support as sp
from rover_stability.model import vec3
from rover_stability.model.attitude import (
    HINT_NO_CONTACT,
    kinematic_attitude_soa,
    remove_heading_thesis,
    rotate_about_vertical_thesis,
)
from rover_stability.model.contact import EDGE_PAIRS, EDGE_SPLIT_AXIS
from rover_stability.model.dynamics import Convention, inertial_sign
from rover_stability.model.margins import LevelConfig, LevelMonitor
from rover_stability.model.rover_parameters import RoverParams

if TYPE_CHECKING:
    from rover_stability.model.kernel import KernelInput, KernelParams

CONVENTIONS: tuple[str, ...] = tuple(Convention)


class InputError(ValueError):
    """Model input with a wrong shape, a non-finite value or an out-of-range code."""


#: ModelInput fields and their widths (columns).
_WIDTHS: dict[str, int] = {"joint_position": 12, "joint_velocity": 12, "joint_acceleration": 12,
                           "ground_height": 4, "slope_longitudinal": 4, "slope_lateral": 4, "contact_hint": 4,
                           "attitude": 3, "angular_velocity": 3, "angular_acceleration": 3,
                           "linear_acceleration": 3}
_FLOAT, _UINT8 = np.dtype(float), np.dtype(np.uint8)


def _column_name(field_name: str, column: int) -> str:
    """What column `column` of a ModelInput field is: the joint (frames.JOINTS), the wheel
    (RF, RR, LF, LR) or the REP 103 component (roll/pitch/yaw, x/y/z)."""
    width = _WIDTHS[field_name]
    if width == 12:
        return f"joint {fr.JOINTS[column]}"
    if width == 4:
        return f"wheel {fr.WHEELS[column].upper()}"
    labels = ("roll", "pitch", "yaw") if field_name == "attitude" else ("x", "y", "z")
    return f"{labels[column]} (REP 103)"


@dataclass
class ModelInput:
    """N samples of model input (leading axis N everywhere).

    joint_position, joint_velocity, joint_acceleration: (N, 12) in frames.JOINTS order (rad,
      rad/s, rad/s^2); each leg keeps the thesis's DH sign conventions.
    ground_height: (N, 4) ground elevation under each wheel (m, up); slope_longitudinal,
      slope_lateral: (N, 4) surface pitch and roll under each wheel (rad, TerrainContact.msg);
      contact_hint: (N, 4) uint8 0 unknown / 1 contact / 2 no contact. Wheel order RF, RR, LF, LR.
    attitude: (N, 3) [roll, pitch, yaw] (rad, R = Rx(roll) Ry(pitch) Rz(yaw)) or None for the
      kinematic attitude from joints and terrain: the rover's rest pose (rest_pose.py; three or
      four wheels on their ground, none below).
    angular_velocity, angular_acceleration: (N, 3) of the platform in the gravity-aligned frame
      (rad/s, rad/s^2), or None for zero. Ignored (taken as zero) in the `thesis` convention.
    linear_acceleration: (N, 3) of the platform centre in the gravity-aligned frame, WITHOUT
      gravity (m/s^2), or None for the thesis's a4 theta4'' along the platform's forward axis
      (mean of the two front wheels, left/right signs as in locomotion_DN.m).
    """

    joint_position: np.ndarray
    joint_velocity: np.ndarray
    joint_acceleration: np.ndarray
    ground_height: np.ndarray
    slope_longitudinal: np.ndarray
    slope_lateral: np.ndarray
    contact_hint: np.ndarray
    attitude: Optional[np.ndarray] = None
    angular_velocity: Optional[np.ndarray] = None
    angular_acceleration: Optional[np.ndarray] = None
    linear_acceleration: Optional[np.ndarray] = None

    def __len__(self) -> int:
        jp = self.joint_position
        return jp.shape[0] if type(jp) is np.ndarray else int(np.shape(jp)[0])

    @staticmethod
    def concatenate(parts: Sequence[ModelInput]) -> ModelInput:
        """Inputs with the same None fields, one after the other (samples stacked on axis 0)."""
        kw: dict[str, Any] = {}
        for f in fields(ModelInput):
            vals = [getattr(p, f.name) for p in parts]
            kw[f.name] = None if vals[0] is None else np.concatenate(vals, axis=0)
        return ModelInput(**kw)

    def sample(self, i: int) -> ModelInput:
        """Sample i as a one-sample input."""
        kw: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            kw[f.name] = None if v is None else np.asarray(v)[i:i + 1]
        return ModelInput(**kw)

    def validated(self) -> ModelInput:
        """A copy with float/uint8 arrays, or InputError naming the first bad field."""
        fast = self._validated_fast()
        if fast is not None:
            return fast
        n = None
        out: dict[str, Any] = {}
        for name, width in _WIDTHS.items():
            v = getattr(self, name)
            if v is None:
                out[name] = None
                continue
            try:
                a = np.asarray(v, dtype=np.uint8 if name == "contact_hint" else float)
            except (TypeError, ValueError) as exc:
                raise InputError(f"{name}: not numeric ({exc})") from None
            if a.ndim != 2 or a.shape[1] != width:
                raise InputError(f"{name}: expected shape (N, {width}), got {np.shape(v)}")
            if n is None:
                n = a.shape[0]
            elif a.shape[0] != n:
                raise InputError(f"{name}: {a.shape[0]} samples, other fields have {n}")
            if name == "contact_hint":
                if np.any(np.asarray(v) > 2) or np.any(np.asarray(v) < 0):
                    raise InputError("contact_hint: values must be 0 (unknown), 1 (contact) or 2 (no contact)")
            elif not np.all(np.isfinite(a)):
                bad = np.argwhere(~np.isfinite(a))[0]
                raise InputError(f"{name}: non-finite value at sample {bad[0]}, {_column_name(name, int(bad[1]))}")
            out[name] = a
        if n == 0:
            raise InputError("no samples")
        return ModelInput(**out)

    def _validated_fast(self, check_values: bool = True) -> ModelInput | None:
        """`validated` for the common case (float64 / uint8 arrays of the right shapes, all finite,
        hints <= 2) in a few numpy calls; None when any check fails (then `validated` runs the
        field-by-field checks that name the problem). Without check_values only the types and
        shapes are checked (for the kernel, which checks the values per sample)."""
        n = None
        floats = []
        for name, width in _WIDTHS.items():
            v = getattr(self, name)
            if v is None:
                continue
            if (type(v) is not np.ndarray or v.dtype != (_UINT8 if name == "contact_hint" else _FLOAT)
                    or v.ndim != 2 or v.shape[1] != width or (n is not None and v.shape[0] != n)):
                return None
            n = v.shape[0]
            if name != "contact_hint":
                floats.append(v)
        if not n or self.contact_hint is None:
            return None
        if not check_values:
            return copy.copy(self)
        if self.contact_hint.max() > 2:
            return None
        if not np.isfinite(np.concatenate(floats, axis=1)).all():
            return None
        return copy.copy(self)


@dataclass
class ModelOutput:
    """N samples of model output. REP 103 axes, physical wheel order, edges FRONT, REAR, LEFT, RIGHT.

    attitude: (N, 3) [roll, pitch, yaw] (rad): roll and pitch of the platform in the frame that
      turns with the rover (the frame of every other output), yaw as given or computed
      (kinematic: wheel odometry, eqs 2.59-2.60); the loads do not depend on yaw.
    normal_force: (N, 4) N along each wheel's surface normal; in_contact: (N, 4) bool, the wheel
      carries load in the minimum-norm non-negative distribution (`physical`: the equal-stiffness
      unilateral-spring model, KKT N = max(0, A^T lambda)); a wheel it unloads could still carry
      load in another distribution that balances equally; the margins do not depend on that
      choice (support.py);
    contact_case: (N,) uint8 (contact.CASE_*).
    universal_force, universal_moment: (N, 3) at the platform centre (N, N*m);
    moment_gravity, moment_inertial, moment_normal, moment_joint_torque: (N, 3) its parts (the
    links' weights, their inertial forces, the ground normal forces, the links' inertial torques).
    critical_moments: (N, 4) per edge (N*m; front/rear about y, left/right about x; `physical`:
      NaN where that side is not an edge of the support polygon);
    critical_normal_forces: (N, 4 edges, 4 wheels) normal forces each critical moment assumes.
    margin: (N, 4) signed margin per named edge FRONT, REAR, LEFT, RIGHT (N*m, positive =
      stable): `thesis` convention, the listing's sigma (universal - critical) moment; `physical`,
      the edge margin of that rectangle side (front rf-lf, rear rr-lr, left lf-lr, right rf-rr),
      NaN when it is not an edge of the support polygon. margin_per_weight: (N, 4) m.
    margin_min, margin_min_per_weight: (N,) the minimum (N*m, m): `thesis`, over `margin`;
      `physical`, over edge_margin, 0 when the support has fewer than two wheels, and at most 0
      when tipping. min_edge: (N,) uint8 index into EDGES of the minimum's edge, or
      support.NO_EDGE (255) when it is not a rectangle side (a diagonal, or no edge).
    support: (N, 4) bool, the wheels that may carry load (not hinted NO_CONTACT): they span the
      support polygon (support.py). support_count: (N,) uint8 their number.
    edge_margin: (N, 6) the exact moment of the applied load about each edge of the support
      polygon (N*m, positive = restoring), support.PAIRS order (rf-lf front, rr-lr rear, lf-lr
      left, rf-rr right, rf-lr, rr-lf), NaN where the pair is not an edge; edge_margin_per_weight: (N, 6) m;
      edge_count: (N,) uint8 the number of edges (0 to 4).
    margin_min_edge: (N,) uint8 index into support.PAIRS of the minimum's edge (NO_EDGE when the
      support has no edge); tipping: (N,) bool, no non-negative normal-force distribution
      balances the load (margins.is_tipping of balance_residual).
    joint_torques: (N, 12) generalized joint torques in frames.JOINTS order (N*m).
    balance_residual: (N, 3) residuals of the support-plane balance equations (N, N*m, N*m).
    contact_points: (N, 4, 3) wheel-ground contact points relative to the platform centre (m);
    surface_normals: (N, 4, 3) unit ground normals under the wheels;
    centre_of_mass: (N, 3) the rover's centre of mass relative to the platform centre (m);
    applied_force, applied_moment: (N, 3) the links' weights plus inertial loads (per the
    convention) and their moment about the platform centre (N, N*m): everything but the ground.
    weight: the rover's weight (N).
    """

    attitude: np.ndarray
    normal_force: np.ndarray
    in_contact: np.ndarray
    contact_case: np.ndarray
    universal_force: np.ndarray
    universal_moment: np.ndarray
    moment_gravity: np.ndarray
    moment_inertial: np.ndarray
    moment_normal: np.ndarray
    moment_joint_torque: np.ndarray
    critical_moments: np.ndarray
    critical_normal_forces: np.ndarray
    margin: np.ndarray
    margin_per_weight: np.ndarray
    margin_min: np.ndarray
    margin_min_per_weight: np.ndarray
    min_edge: np.ndarray
    joint_torques: np.ndarray
    balance_residual: np.ndarray
    contact_points: np.ndarray
    surface_normals: np.ndarray
    centre_of_mass: np.ndarray
    applied_force: np.ndarray
    applied_moment: np.ndarray
    edge_margin: np.ndarray
    support: np.ndarray
    edge_margin_per_weight: np.ndarray
    edge_count: np.ndarray
    support_count: np.ndarray
    margin_min_edge: np.ndarray
    tipping: np.ndarray
    weight: float
    convention: str = "physical"

    def __len__(self) -> int:
        return int(self.margin.shape[0])

    def sample(self, i: int) -> ModelOutput:
        kw = {f.name: (getattr(self, f.name) if f.name in _SCALAR_FIELDS else getattr(self, f.name)[i:i + 1])
              for f in fields(self)}
        return ModelOutput(**kw)

    def reached(self, tolerance: float = 1e-9) -> np.ndarray:
        """(N,) True where the margin has reached zero (margin_min <= tol * weight) and, in the
        `physical` convention, also where the rover is tipping or fewer than three wheels may
        carry load (margins.support_alarm_reason): the level is ALARM there whatever the
        thresholds (LevelMonitor)."""
        reached = self.margin_min <= tolerance * self.weight
        if self.convention == "thesis":
            return reached
        return reached | self.tipping | (self.support_count < 3)

    def alarm_reason(self, i: int = 0) -> str:
        """margins.support_alarm_reason of sample i ("" when the thresholds decide; always ""
        in the `thesis` convention, whose margins are the listing's)."""
        if self.convention == "thesis":
            return ""
        return stab.support_alarm_reason(int(self.support_count[i]), bool(self.tipping[i]),
                                         sp.pair_name(int(self.margin_min_edge[i])))

    def margin_min_edge_name(self, i: int = 0) -> str:
        """The name of sample i's minimum edge (support.PAIR_NAMES; "" when there is none)."""
        return sp.pair_name(int(self.margin_min_edge[i]))


#: ModelOutput fields that are not per-sample arrays.
_SCALAR_FIELDS = frozenset(("weight", "convention"))


class RoverModel:
    """The stability model for one rover and one dynamics convention.

    backend: "numba" (the compiled per-sample kernel of kernel.py), "numpy" (the vectorised
    reference, `_evaluate`) or "auto" (numba when it imports and the environment variable
    ROVER_STABILITY_FASTPATH is not "0"). `self.backend` is the one that runs. Both give the same
    outputs (to rounding) and raise the same errors: where the kernel meets a sample the numpy
    path would reject, the numpy path runs on the whole input and raises."""

    def __init__(self, params: RoverParams, convention: str = "physical", backend: str = "auto") -> None:
        if convention not in CONVENTIONS:
            raise ValueError(f"unknown dynamics convention {convention!r}; use one of {CONVENTIONS}")
        inertial_sign(convention)
        self.params = params
        self.convention = convention
        self.backend = _select_backend(backend)
        self._kernel_params: KernelParams | None = None
        if self.backend == "numba":
            self._kernel_params = _kernel_params(params, self.convention)
        # the joint limits (check_joint_limits) as plain floats, MAX_JOINT_ANGLE included: `step`'s test
        limits = np.clip(params.joint_limits, -MAX_JOINT_ANGLE, MAX_JOINT_ANGLE)
        self._lower: list[float] = limits[:, 0].tolist()
        self._upper: list[float] = limits[:, 1].tolist()

    def step(self, sample: ModelInput) -> ModelOutput:
        """One sample (N = 1) through the same computation as `evaluate`. With the numba backend a
        sample whose fields have the validated dtypes and shapes and whose joints lie within
        their limits goes straight to the kernel (`_step_kernel`); any other sample, or one the
        kernel refuses, through `evaluate`, which raises the error."""
        if len(sample) != 1:
            raise InputError(f"step takes one sample, got {len(sample)}")
        if self._kernel_params is not None:
            arrays = _one_sample_arrays(sample)
            if arrays is not None and self._within_limits(sample.joint_position):
                out = self._step_kernel(arrays)
                if out is not None:
                    return out
        check_joint_limits(self.params, sample.joint_position)
        return self.evaluate(sample)

    def kernel_arguments(self, inp: ModelInput) -> tuple[KernelInput, KernelParams] | None:
        """The compiled kernel's KernelInput and KernelParams for `inp` as `step` (one sample) or
        `evaluate` (more) would pass them — the numba backend, fields of the validated dtypes and
        shapes, joints within their limits, a kinematic attitude where there is none — or None
        where `step` / `evaluate` would not run the kernel directly (then they decide, or raise).
        For callers that run the model's kernel inside their own compiled code
        (pipeline/known_kernel.py)."""
        par = self._kernel_params
        if par is None:
            return None
        if len(inp) == 1:
            arrays = _one_sample_arrays(inp)
            if arrays is None or not self._within_limits(inp.joint_position):
                return None
        else:
            plain = inp._validated_fast(check_values=False) if inp.attitude is not None else None
            if plain is None:
                return None
            try:
                check_joint_limits(self.params, inp.joint_position)
            except InputError:
                return None
            arrays = [None if v is None else _writeable(np.ascontiguousarray(v))
                      for v in (getattr(plain, name) for name in _WIDTHS)]
        kernel_input = _kernel_input_of(par, arrays)
        return None if kernel_input is None else (kernel_input, par)

    def _within_limits(self, joint_position: np.ndarray) -> bool:
        """Whether the joints (1, 12) lie within their limits and MAX_JOINT_ANGLE (False for NaN:
        check_joint_limits and the kernel then decide)."""
        row = joint_position[0].tolist()
        return all(map(operator.le, self._lower, row)) and all(map(operator.le, row, self._upper))

    def _step_kernel(self, arrays: list[np.ndarray | None]) -> ModelOutput | None:
        """`step` by the serial kernel on a one-sample input's arrays (`_one_sample_arrays`); None
        where the kernel (or the kinematic attitude) refuses the sample."""
        par = self._kernel_params
        assert par is not None
        kernel_input = _kernel_input_of(par, arrays)
        if kernel_input is None:
            return None
        # kernel.evaluate_rows' compiled body directly (its KernelOutput fields as a tuple)
        rows, in_contact, case, status = _compiled().rows_serial(*kernel_input, *par)
        if status[0]:
            return None
        return self._output_compiled(rows, in_contact, case)

    def evaluate(self, inp: ModelInput) -> ModelOutput:
        """N samples, vectorised. Raises InputError, AttitudeError or ContactError on bad input.

        Every sample's result depends on that sample only; long inputs run in blocks of
        EVALUATE_BLOCK samples (the working set then stays in the CPU caches) on the numpy
        backend, and on all of numba's threads (fastpath.evaluate_rows_parallel, NUMBA_NUM_THREADS)
        from fastpath.PARALLEL_MIN_SAMPLES samples on with the numba backend."""
        check_joint_limits(self.params, inp.joint_position)
        tried = False
        if self._kernel_params is not None and inp.attitude is not None:
            # the kernel checks the values (finite, hints <= 2) itself: only dtypes and shapes here
            plain = inp._validated_fast(check_values=False)
            if plain is not None:
                tried = True
                out = self._evaluate_kernel(_contiguous(plain))
                if out is not None:
                    return out
        inp = inp.validated()
        if self._kernel_params is not None and not tried:
            out = self._evaluate_kernel(_contiguous(inp))
            if out is not None:
                return out
        n = len(inp)
        if n <= EVALUATE_BLOCK:
            return self._evaluate(inp)
        try:
            parts = [self._evaluate(_rows(inp, slice(i, i + EVALUATE_BLOCK))) for i in range(0, n, EVALUATE_BLOCK)]
        except ValueError:
            # report the error as one pass over all samples does (sample numbers, first check)
            return self._evaluate(inp)
        return _concatenate(parts)

    def _evaluate_kernel(self, inp: ModelInput, parallel: bool = True) -> ModelOutput | None:
        """`_evaluate` by the compiled kernel (fastpath.evaluate_rows) on input whose arrays have
        the validated dtypes and shapes and are C-contiguous (finiteness and hint range are
        checked in the kernel); None where any sample needs the numpy path (an error to raise).
        From fastpath.PARALLEL_MIN_SAMPLES samples on (unless not parallel) the parallel kernel
        runs (the same results bit for bit on numba's threads); `step` never starts threads."""
        from rover_stability.model import kernel as fastpath
        parallel = parallel and len(inp) >= fastpath.PARALLEL_MIN_SAMPLES
        kernel = fastpath.evaluate_rows_parallel if parallel else fastpath.evaluate_rows
        assert self._kernel_params is not None           # set for the numba backend
        kernel_input = _kernel_input(self._kernel_params, inp)
        if kernel_input is None:
            return None
        out = kernel(kernel_input, self._kernel_params)
        if out.status.any():
            return None
        return self._output_compiled(out.rows, out.in_contact, out.case)

    def _evaluate(self, inp: ModelInput) -> ModelOutput:
        """`evaluate` of validated input in one pass (numpy)."""
        return self._output(*self._evaluate_rows(inp))

    def _evaluate_rows(self, inp: ModelInput) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`_evaluate` up to the output table: rows (_N_ROWS, N) (layout: _output_layout),
        in-contact flags (4, N) and contact case (N,). Inside, arrays are component-first and
        sample-last in the thesis's frames and leg order (vec3.py): vectors (3, ..., N)."""
        p = self.params
        n = len(inp)
        thesis = self.convention == "thesis"
        q = _legs(inp.joint_position)                                 # (4 legs, 4 joints, N)
        qd = _legs(inp.joint_velocity)
        qdd = _legs(inp.joint_acceleration)
        bz = _wheels(inp.slope_longitudinal)                          # (4, N)
        by = _wheels(inp.slope_lateral)
        hint = _wheels(inp.contact_hint)
        if inp.attitude is None:
            att = kinematic_attitude_soa(p, q, _wheels(inp.ground_height), bz, hint)   # (3, N)
        else:
            att = _vec(inp.attitude, _REP_ATTITUDE_TO_THESIS)
        yaw_reported = att[0]
        # The loads do not depend on the rover's heading: compute in the gravity-aligned frame
        # that turns with the rover (the thesis's yaw psi = 0), so a turning rover (or the
        # kinematic yaw of eqs 2.59-2.60, which grows with wheel odometry) changes nothing.
        att, A, heading = remove_heading_thesis(att)
        zeros = np.zeros((3, n))
        if thesis or inp.angular_velocity is None:
            w0 = zeros
        else:
            w0 = rotate_about_vertical_thesis(_vec(inp.angular_velocity), heading)
        if thesis or inp.angular_acceleration is None:
            wd0 = zeros
        else:
            wd0 = rotate_about_vertical_thesis(_vec(inp.angular_acceleration), heading)
        a0 = (None if inp.linear_acceleration is None
              else rotate_about_vertical_thesis(_vec(inp.linear_acceleration), heading))
        R, o, com, Y, S = applied_loads_soa(p, self.convention, q, qd, qdd, bz, att, A, w0, wd0, a0)
        m_gravity, m_inertial, m_torque, F = S[:, 0], S[:, 1], S[:, 2], S[:, 3]
        M = m_gravity + m_inertial + m_torque
        normals = kin.surface_normals_soa(bz, by)                     # (3, 4, N)
        contact = o[:, :, 4]                                          # (3, 4, N)
        ct._check_geometry(contact)
        geo = ct._Geo(contact, normals, F, M)
        allowed = hint != HINT_NO_CONTACT
        if thesis:
            edge_forces = ct._pair_forces(geo, EDGE_PAIRS, EDGE_SPLIT_AXIS)      # (4 edges, 4, N)
            N, in_contact, case, residual = ct._solve_thesis(geo, allowed, att[1], att[2])
        else:
            edge_forces = ct._pair_forces(geo, EDGE_PAIRS, None)
            N, in_contact, case, residual = ct._solve_general(geo, allowed, edge_forces)
        f_c = N[None] * normals                                       # contact_forces
        pxf = vec3.cross(contact, f_c)
        u_force, m_normal = dyn._universal_wrench(F, M, f_c, pxf)
        u_moment = M + m_normal
        Q = dyn._joint_torques(R, o, com, Y[:, 3], Y[:, 2], f_c, pxf)   # (4, 4, N)
        crit, _ = stab._critical_moments(M, contact, normals, edge_forces)
        marg = stab._margins(u_moment, crit)                          # (4 edges, N)
        edge_marg = sp._edge_margins(contact, geo.nu, F, M, allowed, _THESIS_PAIRS)   # (6 pairs, N)
        # the outputs as sample-last rows (layout: _output_layout); the leading block is checked
        rows = np.concatenate([u_force, u_moment, m_gravity, m_inertial, m_normal, m_torque, N, crit, marg,
                               Q.reshape(16, n), att, edge_forces.reshape(16, n), residual,
                               contact.reshape(12, n), normals.reshape(12, n), kin.centre_of_mass_soa(p, com),
                               F, M, edge_marg, allowed.astype(float)])
        if not np.isfinite(rows[:_CHECKED_ROWS]).all():
            raise InputError("the model produced a non-finite value (degenerate input)")
        rows[_OUT_FIRST["attitude"]] = yaw_reported                  # psi as given (or kinematic)
        return rows, in_contact, case

    def _output(self, rows: np.ndarray, in_contact: np.ndarray, case: np.ndarray) -> ModelOutput:
        """ModelOutput from the output table rows (_N_ROWS, N), in-contact flags (4, N) (thesis
        order) and contact case (N,)."""
        flat = rows.take(_OUT_TAKE, axis=0).T                         # (N, columns of _OUT_FIELDS)
        out = {name: _field(flat[:, a:b], shape) for name, (a, b, shape) in _OUT_FIELDS.items()}
        return self._finish(out, _field(in_contact.take(fr.THESIS_TO_PHYSICAL, axis=0).T, (4,)), case)

    def _output_compiled(self, rows: np.ndarray, in_contact: np.ndarray, case: np.ndarray) -> ModelOutput:
        """`_output` by the compiled finish (output_kernel.finish_rows, `_finish`'s rules; the numba
        backend's one output path, n = 1 for `step` and n samples for `evaluate`): rows (_N_ROWS, n),
        in_contact (4, n) (thesis order), case (n,). The fields are views of three records (the
        table's columns `_ROW_RECORD`, the derived margins `_DERIVED_RECORD`, the flags and codes
        `_FLAG_RECORD`): one array per record instead of one per field; C-contiguous for n = 1,
        copied to C-contiguous arrays for n > 1."""
        compiled = _compiled()
        n = rows.shape[1]
        table, derived = np.empty((n, _N_TAKE)), np.empty((n, compiled.N_DERIVED))
        flags = np.empty((n, compiled.N_FLAGS), np.uint8)
        weight = self.params.weight
        # C-contiguous (the one compiled signature: the serial kernel's n-sample table is strided)
        rows, in_contact = np.ascontiguousarray(rows), np.ascontiguousarray(in_contact)
        compiled.finish_rows(rows, in_contact, _FINISH_INDEX, _N_TAKE, self.convention == "thesis", weight,
                             stab.TIPPING_TOLERANCE * weight, table, derived, flags)
        return self.output_of_records(table, derived, flags, case)

    def output_of_records(self, table: np.ndarray, derived: np.ndarray, flags: np.ndarray,
                          case: np.ndarray) -> ModelOutput:
        """ModelOutput of the compiled finish's three records (output_kernel.finish_rows' table
        (n, N_TAKE), derived (n, N_DERIVED), flags (n, N_FLAGS); see `_output_compiled`) and the
        contact case (n,)."""
        n = table.shape[0]
        records = (np.frombuffer(table, _ROW_RECORD), np.frombuffer(derived, _DERIVED_RECORD),
                   np.frombuffer(flags, _FLAG_RECORD))
        if n == 1:
            # each record's fields in one C-level call, then in ModelOutput's order (_OUTPUT_ORDER)
            got = (*_RECORD_FIELDS[0](records[0]), *_RECORD_FIELDS[1](records[1]), *_RECORD_FIELDS[2](records[2]),
                   case)
            values = [got[i] for i in _OUTPUT_ORDER]
        else:
            values = [case if source < 0 else np.ascontiguousarray(records[source][name])
                      for source, name in _OUTPUT_SOURCES]
        return ModelOutput(*values, self.params.weight, self.convention)  # type: ignore[call-arg]

    def _finish(self, out: dict[str, np.ndarray], in_contact: np.ndarray, case: np.ndarray) -> ModelOutput:
        """ModelOutput from the table's fields (REP 103, physical order): the margins by
        convention (see ModelOutput), their minimum and its edge, the support and tipping flags."""
        weight = self.params.weight
        edge = out["edge_margin"]                                     # (N, 6)
        support = out.pop("support") > 0.5
        is_edge = ~np.isnan(edge)
        tipping = stab.is_tipping(out["balance_residual"], weight)
        tie = 1e-12 * weight
        if self.convention == "thesis":
            marg = out["margin"]
            # the first edge within a rounding tolerance of the minimum (ties, e.g. left = right
            # on symmetric ground, then give the same edge in step and evaluate)
            mmin = marg.min(axis=1)
            min_edge = np.argmax(marg <= (mmin + tie)[:, None], axis=1).astype(np.uint8)
            min_pair = sp.RECTANGLE_PAIRS[min_edge].astype(np.uint8)
        else:
            any_edge = is_edge.any(axis=1)
            filled = np.where(is_edge, edge, np.inf)
            mmin = np.where(any_edge, filled.min(axis=1), 0.0)
            min_pair = np.where(any_edge, np.argmax(filled <= (mmin + tie)[:, None], axis=1),
                                sp.NO_EDGE).astype(np.uint8)
            mmin = np.where(tipping, np.minimum(mmin, 0.0), mmin)
            marg = np.ascontiguousarray(edge[:, sp.RECTANGLE_PAIRS])
            out["margin"] = marg
            # a rectangle side that is not an edge of the support has no critical moment either
            out["critical_moments"] = np.where(np.isnan(marg), np.nan, out["critical_moments"])
            min_edge = _PAIR_TO_EDGE[min_pair]
        return ModelOutput(
            **out, margin_per_weight=marg / weight, margin_min=mmin, margin_min_per_weight=mmin / weight,
            in_contact=in_contact, contact_case=case, min_edge=min_edge, weight=weight,
            support=support, edge_margin_per_weight=edge / weight,
            edge_count=is_edge.sum(axis=1).astype(np.uint8), support_count=support.sum(axis=1).astype(np.uint8),
            margin_min_edge=min_pair, tipping=tipping, convention=self.convention,
        )

    def levels(self, t: np.ndarray, out: ModelOutput, config: LevelConfig | None = None) -> np.ndarray:
        """Alarm levels (N,) over a time series (s), with a fresh LevelMonitor."""
        mon = LevelMonitor(config or LevelConfig())
        return mon.run(np.asarray(t, float), out.margin_min_per_weight, out.reached())


def applied_loads_soa(params: RoverParams, convention: str, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                      bz: np.ndarray, att: np.ndarray, A: np.ndarray, w0: np.ndarray, wd0: np.ndarray,
                      a0: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The model's kinematics and link loads (the stage of `RoverModel._evaluate_rows` before the
    ground), thesis frames, sample-last: joints q, qd, qdd (4 legs, 4 joints, N), slopes bz (4, N),
    the heading-free attitude att (3, N) and its A_U_OR (3, 3, N), platform rates w0, wd0 and
    acceleration a0 (3, N; a0 None: the thesis's a4 theta4'' along the platform's forward axis).
    Returns R (3, 3, 4, 5, N), o, com (3, 4, 5, N) and the link loads Y, S (dynamics._link_loads:
    the applied force is S[:, 3], the applied moment S[:, 0] + S[:, 1] + S[:, 2]). Complex inputs
    give complex outputs (advisor/sensitivity.py's complex step)."""
    if a0 is None:
        a_fwd = params.a[3] * (qdd[0, 3] - qdd[2, 3]) / 2.0
        a0 = a_fwd * A[:, 1]
    R, o, com, _ = kin.frames_soa(params, q, bz, att[2], A)
    assert com is not None
    ww, a_com = dyn._forward_recursion(R, o, com, qd, qdd, w0, wd0, a0)
    Y, S = dyn._link_loads(params, R, com, ww, a_com, inertial_sign(convention))
    return R, o, com, Y, S


#: Largest |joint angle| (rad) the model accepts, continuous joints included: at 1e9 rad one ulp is
#: 1.2e-7 rad (a wheel of radius 0.05 m would have rolled 50 000 km); beyond it a sine or cosine
#: loses its digits fast (at 1e17 rad one ulp is 16 rad: the angle means nothing).
MAX_JOINT_ANGLE = 1e9


def check_joint_limits(params: RoverParams, joint_position: np.ndarray) -> None:
    """Raise InputError for the first sample whose joints (N, 12) (frames.JOINTS order, rad) lie
    outside params.joint_limits or beyond MAX_JOINT_ANGLE, naming the joint, its value and its
    limits (and the sample when N > 1). Non-finite values and bad shapes pass (ModelInput.validated
    and the kernel report them)."""
    q = joint_position
    if type(q) is not np.ndarray or q.ndim != 2 or q.shape[1] != 12 or q.dtype != _FLOAT:
        try:
            q = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            return
        if q.ndim != 2 or q.shape[1] != 12:
            return
    lim = params.joint_limits
    if q.shape[0] == 1:                                   # one sample (step): plain floats are faster
        row = q[0].tolist()
        if all(lo <= v <= hi and -MAX_JOINT_ANGLE <= v <= MAX_JOINT_ANGLE
               for v, (lo, hi) in zip(row, lim.tolist())):
            return
    with np.errstate(invalid="ignore"):
        bad = (q < lim[:, 0]) | (q > lim[:, 1]) | (np.abs(q) > MAX_JOINT_ANGLE)
    if not bad.any() or not (bad := bad & np.isfinite(q)).any():
        return
    i, j = (int(x) for x in np.argwhere(bad)[0])
    v, (lo, hi) = float(q[i, j]), lim[j]
    where = f" (sample {i})" if q.shape[0] > 1 else ""
    if abs(v) > MAX_JOINT_ANGLE:
        raise InputError(f"{fr.JOINTS[j]} at {v:.4g} rad: so large that its sine and cosine have lost all "
                         f"precision (|angle| > {MAX_JOINT_ANGLE:g} rad){where}")
    raise InputError(f"{fr.JOINTS[j]} at {v:.4g} rad outside [{lo:.4g}, {hi:.4g}] rad{where}")


#: Samples per block of `RoverModel.evaluate` (long inputs).
EVALUATE_BLOCK = 1024

#: Thesis-leg joint layout: _LEG_JOINTS[leg, k] is the column of frames.JOINTS that is joint k
#: of thesis leg `leg` (frames.joints_to_thesis_legs); _LEGS_TO_JOINTS the way back
#: (frames.thesis_legs_to_joints) as flat (leg * 4 + k) indices.
_LEG_JOINTS = fr.joints_to_thesis_legs(np.arange(12.0)).astype(np.intp)
_LEGS_TO_JOINTS = fr.thesis_legs_to_joints(np.arange(16.0).reshape(4, 4)).astype(np.intp)
#: REP 103 [roll, pitch, yaw] -> thesis [psi, phi, theta] and back (frames.attitude_from_rep/_to_rep).
_REP_ATTITUDE_TO_THESIS = fr.REP_ATTITUDE_TO_THESIS


def _legs(x: np.ndarray) -> np.ndarray:
    """Joints (N, 12) in frames.JOINTS order -> per thesis leg, sample-last (4, 4, N)."""
    return x.T.take(_LEG_JOINTS, axis=0)


def _wheels(x: np.ndarray) -> np.ndarray:
    """Per-wheel values (N, 4) in physical order -> thesis order, sample-last (4, N)."""
    return x.T.take(fr.PHYSICAL_TO_THESIS, axis=0)


def _vec(x: np.ndarray, order: np.ndarray = fr.REP_AXES_TO_THESIS) -> np.ndarray:
    """REP 103 vectors (N, 3) -> thesis axes, component-first (3, N) (a copy)."""
    return x.T.take(order, axis=0)


def _output_layout() -> tuple[dict[str, int], np.ndarray, dict[str, tuple[int, int, tuple[int, ...]]], int]:
    """How `_evaluate` assembles ModelOutput from its stacked rows (sample-last, thesis frames
    and order): the first row of each source, the rows to take for the output columns (REP 103
    axes, physical wheel order, frames.JOINTS), and each field's columns and per-sample shape.
    Also the number of leading rows checked for finiteness (those RoverModel has always checked).
    first["rows"] is the number of rows."""
    sources = [("universal_force", 3), ("universal_moment", 3), ("moment_gravity", 3), ("moment_inertial", 3),
               ("moment_normal", 3), ("moment_joint_torque", 3), ("normal_force", 4), ("critical_moments", 4),
               ("margin", 4), ("joint_torques", 16), ("attitude", 3), ("critical_normal_forces", 16),
               ("balance_residual", 3), ("contact_points", 12), ("surface_normals", 12), ("centre_of_mass", 3),
               ("applied_force", 3), ("applied_moment", 3), ("edge_margin", 6), ("support", 4)]
    first, row = {}, 0
    for name, k in sources:
        first[name] = row
        row += k
    first["rows"] = row                                           # the table's row count
    rep, phys = fr.THESIS_AXES_TO_REP, fr.THESIS_TO_PHYSICAL
    picks: dict[str, tuple[list[int], tuple[int, ...]]] = {
        "attitude": (list(fr.THESIS_ATTITUDE_TO_REP), (3,)),      # [phi, theta, psi] = [roll, pitch, yaw]
        "normal_force": (list(phys), (4,)), "critical_moments": (list(range(4)), (4,)),
        "margin": (list(range(4)), (4,)), "balance_residual": (list(range(3)), (3,)),
        "edge_margin": (list(range(6)), (6,)), "support": (list(phys), (4,)),
        "joint_torques": (list(_LEGS_TO_JOINTS), (12,)),
        "critical_normal_forces": ([e * 4 + phys[w] for e in range(4) for w in range(4)], (4, 4)),
        "contact_points": ([rep[a] * 4 + phys[w] for w in range(4) for a in range(3)], (4, 3)),
        "surface_normals": ([rep[a] * 4 + phys[w] for w in range(4) for a in range(3)], (4, 3)),
    }
    take: list[int] = []
    fields_: dict[str, Any] = {}
    for name, _ in sources:
        idx, shape = picks.get(name, (list(rep), (3,)))
        fields_[name] = (len(take), len(take) + len(idx), shape)
        take += [first[name] + i for i in idx]
    return first, np.array(take), fields_, first["attitude"]


def _field(cols: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Columns (N, k) of the output table -> a C-contiguous (N,) + shape array."""
    return np.ascontiguousarray(cols).reshape((cols.shape[0],) + shape)


_OUT_FIRST, _OUT_TAKE, _OUT_FIELDS, _CHECKED_ROWS = _output_layout()
#: Rows of the output table.
_N_ROWS = _OUT_FIRST["rows"]
#: The output columns (the table's rows taken by _OUT_TAKE) of a sample as one record: each
#: field's view has the shape of `_output`'s (`RoverModel._output_compiled`).
_ROW_RECORD = np.dtype([(name, np.float64, shape) for name, (_, _, shape) in _OUT_FIELDS.items()])
#: Its column count.
_N_TAKE = len(_OUT_TAKE)
#: The derived margins of a sample, in the order output_kernel.finish_rows writes them.
_DERIVED_RECORD = np.dtype([("margin", np.float64, (4,)), ("critical_moments", np.float64, (4,)),
                            ("margin_per_weight", np.float64, (4,)), ("edge_margin_per_weight", np.float64, (6,)),
                            ("margin_min", np.float64), ("margin_min_per_weight", np.float64)])
#: The flags and codes of a sample (one byte each), in the order output_kernel.finish_rows writes them.
_FLAG_RECORD = np.dtype([("in_contact", np.bool_, (4,)), ("support", np.bool_, (4,)), ("tipping", np.bool_),
                         ("min_edge", np.uint8), ("edge_count", np.uint8), ("support_count", np.uint8),
                         ("margin_min_edge", np.uint8)])


def _output_sources() -> tuple[tuple[int, str], ...]:
    """Where each per-sample field of ModelOutput (in its field order) comes from in
    `_output_compiled`: (0 the table's record, 1 the derived, 2 the flags; -1 the contact case,
    field name). The table's margin, critical_moments and support are not taken: derived."""
    derived = set(_DERIVED_RECORD.names or ())
    flags = set(_FLAG_RECORD.names or ())
    out = []
    for f in fields(ModelOutput):
        if f.name in _SCALAR_FIELDS:
            continue
        out.append((-1 if f.name == "contact_case" else 1 if f.name in derived else 2 if f.name in flags else 0,
                    f.name))
    assert all(name in _OUT_FIELDS for source, name in out if source == 0)
    return tuple(out)


_OUTPUT_SOURCES = _output_sources()
#: Per record (0 the table's, 1 the derived, 2 the flags) a getter of its fields that ModelOutput
#: takes (in _OUTPUT_SOURCES order), and where each of ModelOutput's per-sample fields is in their
#: concatenation with the contact case last (`output_of_records`).
_RECORD_NAMES = tuple(tuple(name for source, name in _OUTPUT_SOURCES if source == k) for k in range(3))
_RECORD_FIELDS = tuple(operator.itemgetter(*names) for names in _RECORD_NAMES)
_OUTPUT_ORDER = tuple(
    sum(len(_RECORD_NAMES[j]) for j in range(3)) if source < 0
    else sum(len(_RECORD_NAMES[j]) for j in range(source)) + _RECORD_NAMES[source].index(name)
    for source, name in _OUTPUT_SOURCES)


def _columns(name: str) -> slice:
    """The columns of one sample's output (_OUT_FIELDS) that field `name` spans."""
    a, b, _ = _OUT_FIELDS[name]
    return slice(a, b)


#: output_kernel.finish_rows' `index`: the table rows of the output columns (_OUT_TAKE), of the
#: values the finish reads (edge margins, allowed flags, residual, margins, critical moments),
#: support.RECTANGLE_PAIRS and frames.THESIS_TO_PHYSICAL.
_FINISH_NAMES = ("edge_margin", "support", "balance_residual", "margin", "critical_moments")
_FINISH_INDEX = np.concatenate([_OUT_TAKE] + [_OUT_TAKE[_columns(name)] for name in _FINISH_NAMES]
                               + [sp.RECTANGLE_PAIRS, fr.THESIS_TO_PHYSICAL]).astype(np.int64)
#: For compiled code that finishes the kernel's rows itself (pipeline/known_kernel.py): finish_rows'
#: index and n_take, and the first output-table column of contact_points, surface_normals,
#: centre_of_mass, applied_force, applied_moment and attitude (ModelOutput's columns in the record).
FINISH_INDEX, N_TAKE = _FINISH_INDEX, _N_TAKE
OUTPUT_COLUMNS = np.array([_OUT_FIELDS[name][0] for name in ("contact_points", "surface_normals", "centre_of_mass",
                                                              "applied_force", "applied_moment", "attitude")], np.int64)
#: Wheel pairs (support.PAIRS) in the thesis's leg order, for the table's edge_margin rows.
_THESIS_PAIRS = fr.PHYSICAL_TO_THESIS[sp.PAIRS]
#: EDGES index of each support.PAIRS index (and of NO_EDGE at 255): NO_EDGE for the diagonals.
_PAIR_TO_EDGE = np.full(256, sp.NO_EDGE, np.uint8)
_PAIR_TO_EDGE[sp.RECTANGLE_PAIRS] = np.arange(4)
#: thesis [psi, phi, theta] -> REP 103 [roll, pitch, yaw] (the inverse of _REP_ATTITUDE_TO_THESIS).
_THESIS_ATTITUDE_TO_REP = np.argsort(_REP_ATTITUDE_TO_THESIS)
#: The same as int64 (the compiled kinematic attitude's argument).
_THESIS_ATTITUDE_TO_REP_INT = _THESIS_ATTITUDE_TO_REP.astype(np.int64)

class Backend(enum.StrEnum):
    """RoverModel's implementation: `numba` (the compiled kernel), `numpy` (the vectorised
    reference) or `auto` (numba unless ROVER_STABILITY_FASTPATH=0 or numba is missing)."""

    AUTO = "auto"
    NUMBA = "numba"
    NUMPY = "numpy"


BACKENDS: tuple[str, ...] = tuple(Backend)
#: Environment variable: "0" makes backend "auto" choose numpy.
FASTPATH_ENV = "ROVER_STABILITY_FASTPATH"


def _select_backend(backend: str) -> str:
    """The backend that runs for the requested one (see RoverModel)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; use one of {BACKENDS}")
    if backend == "numpy" or (backend == "auto" and os.environ.get(FASTPATH_ENV) == "0"):
        return "numpy"
    try:
        from rover_stability.model import kernel  # noqa: F401  (numba)
    except ImportError:
        if backend == "numba":
            raise
        return "numpy"
    return "numba"


def _kernel_params(params: RoverParams, convention: str) -> KernelParams:
    """The kernel's KernelParams for a rover and a dynamics convention (RoverModel builds them
    once): the numbers kinematics and dynamics use, and the layouts of this module (leg, joint,
    wheel, attitude and axis orders, the first row of each of kernel.ROW_SOURCES, the row count
    and the checked rows)."""
    from rover_stability.model.kernel import ROW_SOURCES, KernelParams
    p = params
    return KernelParams(
        thesis=convention == Convention.THESIS,
        dh=np.array([p.theta_offset, p.a, p.d, np.cos(p.alpha), np.sin(p.alpha)], float),
        rc=np.ascontiguousarray(p.rc, float), masses=np.ascontiguousarray(p.masses, float),
        inertia=np.ascontiguousarray(p.inertia, float),
        gravity=float(p.gravity), inertial_sign=float(inertial_sign(convention)), total_mass=float(p.total_mass),
        leg_sign=np.ascontiguousarray(fr.THESIS_LEG_SIGN, float), leg_joints=_LEG_JOINTS.astype(np.int64),
        wheel_order=fr.PHYSICAL_TO_THESIS.astype(np.int64), attitude_order=_REP_ATTITUDE_TO_THESIS.astype(np.int64),
        axis_order=fr.REP_AXES_TO_THESIS.astype(np.int64),
        first_row=np.array([_OUT_FIRST[name] for name in ROW_SOURCES], np.int64),
        edge_pairs=np.ascontiguousarray(_THESIS_PAIRS, np.int64), n_rows=_N_ROWS, n_checked=_CHECKED_ROWS)


def _kernel_input(par: KernelParams, inp: ModelInput) -> KernelInput | None:
    """The kernel's KernelInput for a ModelInput whose arrays have the validated dtypes and shapes
    and are C-contiguous (`_kernel_input_of`)."""
    w = _writeable
    return _kernel_input_of(par, [None if v is None else w(v) for v in (getattr(inp, name) for name in _WIDTHS)])


def _kernel_input_of(par: KernelParams, arrays: Sequence[np.ndarray | None]) -> KernelInput | None:
    """The kernel's KernelInput from a ModelInput's arrays (its fields in order, None where absent;
    validated dtypes and shapes, C-contiguous and writeable): the kinematic attitude computed here
    when it has none (compiled, rest_pose_kernel.kinematic_attitude_rows, with the rover's
    KernelParams); absent vectors as `_NO_VECTOR` with has_* False. None when a sample has no
    kinematic attitude (or a non-finite input): the numpy path then runs and raises."""
    KernelInput = _compiled().KernelInput
    (joint_position, joint_velocity, joint_acceleration, ground_height, slope_longitudinal, slope_lateral,
     contact_hint, attitude, angular_velocity, angular_acceleration, linear_acceleration) = arrays
    assert (joint_position is not None and joint_velocity is not None and joint_acceleration is not None
            and ground_height is not None and slope_longitudinal is not None and slope_lateral is not None
            and contact_hint is not None)                          # required fields (_REQUIRED)
    if attitude is None:
        attitude, status = _compiled().kinematic_attitude_rows(
            joint_position, ground_height, slope_longitudinal, contact_hint, par.leg_joints, par.wheel_order,
            _THESIS_ATTITUDE_TO_REP_INT, par.dh, par.leg_sign, par.rc, par.masses, par.total_mass)
        if status.any():
            return None
    av, aa, la = angular_velocity, angular_acceleration, linear_acceleration
    # positional, in KernelInput's field order (a quarter of the keyword form's cost per step)
    return KernelInput(joint_position, joint_velocity, joint_acceleration, ground_height, slope_longitudinal,
                       slope_lateral, contact_hint, attitude, _NO_VECTOR if av is None else av,
                       _NO_VECTOR if aa is None else aa, _NO_VECTOR if la is None else la,
                       av is not None, aa is not None, la is not None)


@functools.cache
def _compiled() -> Any:
    """The numba backend's compiled functions (kernel.evaluate_rows and KernelInput,
    rest_pose_kernel.kinematic_attitude_rows, output_kernel.finish_rows and its record widths),
    imported once, at the backend's first use (numba loads only then): one cached call per step
    instead of an import statement per function."""
    from rover_stability.model import kernel, output_kernel, rest_pose_kernel
    return types.SimpleNamespace(evaluate_rows=kernel.evaluate_rows, rows_serial=kernel._rows_serial,
                                 KernelInput=kernel.KernelInput,
                                 kinematic_attitude_rows=rest_pose_kernel.kinematic_attitude_rows,
                                 finish_rows=output_kernel.finish_rows, N_DERIVED=output_kernel.N_DERIVED,
                                 N_FLAGS=output_kernel.N_FLAGS)


def _writeable(a: np.ndarray) -> np.ndarray:
    """`a`, or a copy of it when it is read-only: numba types a read-only array apart, so one
    would compile (and cache) a second kernel for the same input, ~1 min on its first call
    (e.g. arrays over a decoded message buffer, np.frombuffer)."""
    return a if a.flags.writeable else a.copy()


#: Stand-in for an absent (None) vector input of the kernel (never read).
_NO_VECTOR = np.zeros((1, 3))


def _one_sample_arrays(inp: ModelInput) -> list[np.ndarray | None] | None:
    """The fields of a one-sample input in order, as the kernel takes them (C-contiguous and
    writeable: copied where not; None where absent), or None when a field is missing that may
    not be, or is not an array of the validated dtype and shape (1, width)."""
    arrays: list[np.ndarray | None] = []
    for name, dtype, shape, required in _ONE_SAMPLE_FIELDS:
        v = getattr(inp, name)
        if v is None:
            if required:
                return None
        elif type(v) is not np.ndarray or (v.dtype is not dtype and v.dtype != dtype) or v.shape != shape:
            return None
        else:
            flags = v.flags
            if not (flags.c_contiguous and flags.writeable):
                v = v.copy()
        arrays.append(v)
    return arrays


#: Fields that may not be None.
_REQUIRED = frozenset(("joint_position", "joint_velocity", "joint_acceleration", "ground_height",
                       "slope_longitudinal", "slope_lateral", "contact_hint"))
#: ModelInput's fields in order (KernelInput's): name, validated dtype, one sample's shape, required.
_ONE_SAMPLE_FIELDS = tuple((name, _UINT8 if name == "contact_hint" else _FLOAT, (1, width), name in _REQUIRED)
                           for name, width in _WIDTHS.items())


def _contiguous(inp: ModelInput) -> ModelInput:
    """A validated input with C-contiguous arrays (the kernel's layout)."""
    kw: dict[str, Any] = {f.name: (None if getattr(inp, f.name) is None else np.ascontiguousarray(getattr(inp, f.name)))
                          for f in fields(inp)}
    return ModelInput(**kw)


def _rows(inp: ModelInput, rows: slice) -> ModelInput:
    """The samples `rows` of a (validated) input."""
    kw: dict[str, Any] = {f.name: (None if getattr(inp, f.name) is None else getattr(inp, f.name)[rows])
                          for f in fields(inp)}
    return ModelInput(**kw)


def _concatenate(parts: list[ModelOutput]) -> ModelOutput:
    """ModelOutputs of consecutive samples -> one."""
    kw: dict[str, Any] = {f.name: (getattr(parts[0], f.name) if f.name in _SCALAR_FIELDS
                   else np.concatenate([getattr(x, f.name) for x in parts]))
          for f in fields(ModelOutput)}
    return ModelOutput(**kw)
