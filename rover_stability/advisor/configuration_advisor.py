"""The configuration advisor: the joint configuration, within the joint limits and a step box,
that maximises the minimum edge margin on the cycle's terrain (issue 21; thesis ch. 6's future
work; Iagnemma et al. 2003 choose a reconfigurable rover's joints the same way).

Problem, for a known cycle (its ModelInput, the hints the geometry set restored):
    maximise  m(x) = margin_min_per_weight of the model at joints x (the eight reconfigurable
              joints; the others, the rates and the accelerations as measured)
    over      x_j in [max(lo_j, x0_j - step), min(hi_j, x0_j + step)] for the allowed joints j
              (config/rover.yaml's limits), x_j = x0_j for the others,
    with      the attitude following x: the kinematic rest pose on the same terrain, or the
              measured (IMU) attitude plus the rest pose's change from x0 to x (as
              sensitivity.py), and wheel contact from geometry (the pipeline's rule,
              pipeline.model_stage.evaluate_with_contact_from_geometry): at least three wheels on
              the ground (support_count >= 3).
m is the minimum of the support polygon's edge margins, piecewise smooth. Method: sequential
linear programming in epigraph form with a trust region: at x, with the edge margins m_k and
their exact derivatives g_k (sensitivity.margin_sensitivities),
    maximise t  subject to  t <= m_k + g_k . d  (every edge k),  d in the box, |d|_inf <= r,
(scipy.optimize.linprog, HiGHS), then the model itself at x + a d for a in STEP_FRACTIONS (one
batch); the best candidate whose margin is higher by more than GAIN_TOLERANCE is the new x, else
the 2 k axis points x +- r e_j are tried (one batch, derivative-free: at a support or edge switch
the derivative is one-sided and the linearisation can mislead), and when none is higher either,
r shrinks by SHRINK. Every value compared is the model's own margin at that configuration, so
the prediction is the model's (not the linearisation), and the advice is never worse than the
current configuration: IMPROVED only for a candidate the model puts higher, otherwise
ALREADY_BEST with the current joints.

Without a derivative to start from (fewer than two wheels, tipping with the margin held at 0), and
without a feasible point after the search, the box's 2 k axis points (k the allowed joints) are
tried. INFEASIBLE: the current configuration has fewer than three wheels on the ground and none of
the configurations searched has three. UNKNOWN (with the reason): a bad request, a criterion or
convention other than the model's edge margin ('thesis' criterion, physical convention), or a
cycle the model refuses.
"""
from __future__ import annotations

import enum
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from rover_stability.advisor import sensitivity as sens
from rover_stability.model import frames as fr
from rover_stability.model import support as sp
from rover_stability.model.attitude import HINT_UNKNOWN
from rover_stability.model.dynamics import Convention
from rover_stability.model.rest_pose import rest_pose_soa
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel
from rover_stability.pipeline.config import Criterion
from rover_stability.pipeline.model_stage import evaluate_with_contact_from_geometry


class AdviceStatus(enum.StrEnum):
    """The outcome of one advice (AdviseConfiguration.srv's status)."""

    IMPROVED = "IMPROVED"
    ALREADY_BEST = "ALREADY_BEST"
    INFEASIBLE = "INFEASIBLE"
    UNKNOWN = "UNKNOWN"


ADVICE_STATUSES: tuple[str, ...] = tuple(AdviceStatus)
#: The largest change per joint when the request gives none (rad; the issue's default).
DEFAULT_MAX_STEP = 0.2
#: A candidate counts as better when its margin per weight is higher by more than this (m).
GAIN_TOLERANCE = 1e-6
#: Fractions of the linear program's step tried by the model in one batch.
STEP_FRACTIONS: tuple[float, ...] = (1.0, 0.5, 0.25)
#: The trust radius shrinks by this factor after a step that did not improve.
SHRINK = 0.25
#: The search stops below this trust radius (rad).
MIN_RADIUS = 1e-4
#: Linear-program iterations at most.
MAX_ITERATIONS = 8
#: The node's time budget (s): its search stops before an iteration that would end after this,
#: so that a call's compute stays within the issue's 20 ms (bench key advise_ms_p50).
NODE_TIME_BUDGET = 0.010
#: The fewest wheels on the ground the advice keeps.
MIN_SUPPORT = 3


@dataclass(frozen=True)
class AdviceRequest:
    """What to plan for. joints: the joints allowed to move (names of
    sensitivity.RECONFIGURABLE_JOINTS; default all eight); max_step: the largest change per joint
    (rad, > 0); linear_acceleration: the platform acceleration to plan for (3,) m/s^2, REP 103,
    gravity-aligned heading frame, without gravity, or None for the cycle's (the latest measured);
    criterion: "" for the advisor's (the node's) criterion, else a pipeline.config.Criterion name."""

    joints: tuple[str, ...] = sens.RECONFIGURABLE_JOINTS
    max_step: float = DEFAULT_MAX_STEP
    linear_acceleration: np.ndarray | None = None
    criterion: str = ""

    def problem(self) -> str:
        """Why the request cannot be served ("" when it can)."""
        unknown = [j for j in self.joints if j not in sens.RECONFIGURABLE_JOINTS]
        if unknown:
            return f"unknown joints {unknown}: the reconfigurable joints are {list(sens.RECONFIGURABLE_JOINTS)}"
        if not self.joints:
            return "no joint allowed to move"
        if not (isinstance(self.max_step, (int, float)) and math.isfinite(self.max_step) and self.max_step > 0):
            return f"max_step must be a positive number of rad, got {self.max_step!r}"
        if self.linear_acceleration is not None:
            a = np.asarray(self.linear_acceleration, float)
            if a.shape != (3,) or not np.isfinite(a).all():
                return f"linear_acceleration must be 3 finite numbers (m/s^2), got {self.linear_acceleration!r}"
        return ""


@dataclass(frozen=True)
class Prediction:
    """The model at one configuration: joint_position (8,) rad (RECONFIGURABLE_JOINTS order),
    attitude (3,) [roll, pitch, yaw] rad (REP 103), support (the wheels on the ground, "rf+rr+lf"),
    support_count, margin_min (N*m), margin_min_per_weight (m), margin_min_edge (support.PAIR_NAMES
    name), edge_margin (6,) N*m (support.PAIRS order, NaN where not an edge); model_input and
    output: the one-sample input the model ran on and its output."""

    joint_position: np.ndarray
    attitude: np.ndarray
    support: str
    support_count: int
    margin_min: float
    margin_min_per_weight: float
    margin_min_edge: str
    edge_margin: np.ndarray
    model_input: ModelInput = field(repr=False)
    output: ModelOutput = field(repr=False)


@dataclass(frozen=True)
class Advice:
    """One advice: status, reason ("" unless UNKNOWN or INFEASIBLE), the recommended
    configuration's prediction and the current one's (None when UNKNOWN), the linear programs
    solved, the model evaluations and the wall time (s)."""

    status: AdviceStatus
    reason: str = ""
    recommended: Prediction | None = None
    current: Prediction | None = None
    iterations: int = 0
    evaluations: int = 0
    elapsed: float = 0.0

    @property
    def gain(self) -> float:
        """advised minus current margin_min_per_weight (m; NaN when either is missing)."""
        if self.recommended is None or self.current is None:
            return math.nan
        return self.recommended.margin_min_per_weight - self.current.margin_min_per_weight


def unknown(reason: str, elapsed: float = 0.0) -> Advice:
    """An UNKNOWN advice with the reason."""
    return Advice(status=AdviceStatus.UNKNOWN, reason=reason, elapsed=elapsed)


def restored_hints(inp: ModelInput, lifted_wheels: Sequence[str]) -> ModelInput:
    """The input with the hints of the wheels the geometry lifted (CycleResult.lifted_wheels,
    "RF", ...) back to UNKNOWN: at another configuration the geometry decides again."""
    if not lifted_wheels:
        return inp
    hint = np.array(inp.contact_hint, np.uint8, copy=True)
    for name in lifted_wheels:
        hint[:, fr.WHEELS.index(name.lower())] = HINT_UNKNOWN
    return replace(inp, contact_hint=hint)


class ConfigurationAdvisor:
    """Advice for one rover model (physical convention), with the pipeline's contact tolerance
    (PipelineConfig.contact_height_tolerance, m) and criterion. time_budget (s, or None): the
    search stops starting new iterations after it (the node's latency bound); max_iterations:
    the linear programs at most."""

    def __init__(self, model: RoverModel, *, contact_height_tolerance: float, criterion: str = Criterion.THESIS,
                 max_iterations: int = MAX_ITERATIONS, time_budget: float | None = None) -> None:
        self.model = model
        self.tolerance = float(contact_height_tolerance)
        self.criterion = str(criterion)
        self.max_iterations = int(max_iterations)
        self.time_budget = time_budget
        limits = model.params.joint_limits[sens.RECONFIGURABLE_COLUMNS]
        self.lower, self.upper = limits[:, 0].copy(), limits[:, 1].copy()

    def advise(self, inp: ModelInput, request: AdviceRequest | None = None, *,
               lifted_wheels: Sequence[str] = (), output: ModelOutput | None = None,
               sensitivity: sens.MarginSensitivity | None = None) -> Advice:
        """Advice for one known cycle: `inp` the one-sample input the model ran on
        (CycleResult.model_input), `lifted_wheels` the wheels the geometry lifted
        (CycleResult.lifted_wheels), `output` the cycle's model output (CycleResult.output; reused
        as the current configuration's when the request keeps the cycle's acceleration, else the
        model runs again), `sensitivity` its margin_sensitivity (reused with `output`, e.g. the one
        the node published). Never raises on bad input: UNKNOWN with the reason."""
        start = time.perf_counter()
        req = request if request is not None else AdviceRequest()
        problem = req.problem() or self._unsupported(req)
        if problem:
            return unknown(problem, time.perf_counter() - start)
        base = restored_hints(inp, lifted_wheels)
        if req.linear_acceleration is not None:
            base = replace(base, linear_acceleration=np.asarray(req.linear_acceleration, float).reshape(1, 3).copy())
        known = (inp, output) if output is not None and req.linear_acceleration is None else None
        try:
            return self._search(base, req, start, known, sensitivity if known is not None else None)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            return unknown(str(exc) or type(exc).__name__, time.perf_counter() - start)

    def _unsupported(self, req: AdviceRequest) -> str:
        if self.model.convention != Convention.PHYSICAL:
            return (f"the advisor maximises the physical convention's edge margin; the model runs the "
                    f"{self.model.convention!r} convention")
        criterion = req.criterion or self.criterion
        if criterion != Criterion.THESIS:
            return (f"the advisor maximises the model's edge margin (criterion {str(Criterion.THESIS)!r}); "
                    f"criterion {criterion!r} is not supported")
        return ""

    # --- the search --------------------------------------------------------------------------
    def _search(self, base: ModelInput, req: AdviceRequest, start: float,
                known: tuple[ModelInput, ModelOutput] | None, known_sensitivity: sens.MarginSensitivity | None
                ) -> Advice:
        x0 = np.asarray(base.joint_position[0, :8], float).copy()
        moving = np.array([j in req.joints for j in sens.RECONFIGURABLE_JOINTS])
        lo = np.where(moving, np.maximum(self.lower, x0 - req.max_step), x0)
        hi = np.where(moving, np.minimum(self.upper, x0 + req.max_step), x0)
        # a current value a hair outside its limits (the model accepted it) stays where it is
        lo, hi = np.minimum(lo, x0), np.maximum(hi, x0)
        evaluator = _Evaluator(self.model, base, self.tolerance)
        current = evaluator.run(x0[None]) if known is None else _Results(
            x0[None], np.array([_value(known[1])[0]]), np.zeros(1, bool), [""], [(known[0], known[1], 0)])
        if current.failed[0]:
            return unknown(f"the model refuses the current configuration: {current.reasons[0]}",
                           time.perf_counter() - start)
        best_x, best_v, best_i = x0, current.value[0], current.prediction(0)
        now = best_i
        iterations = 0
        radius = float(req.max_step)
        sensitivity = (evaluator.sensitivity(now) if known_sensitivity is None
                       else known_sensitivity if known_sensitivity.valid else None)
        per_iteration = 0.0                               # the longest iteration so far (s)
        while iterations < self.max_iterations and radius >= MIN_RADIUS and sensitivity is not None:
            now_t = time.perf_counter()
            if iterations and self.time_budget is not None and now_t - start + per_iteration > self.time_budget:
                break                                     # the next iteration would not fit (the first always runs)
            iterations += 1
            d = _lp_step(sensitivity, best_x, lo, hi, radius, moving)
            if d is None or not np.any(d):
                break
            cands = np.clip(best_x[None] + np.array(STEP_FRACTIONS)[:, None] * d[None], lo, hi)
            res = evaluator.run(cands)
            k = int(np.argmax(res.value))
            if not res.value[k] > best_v + GAIN_TOLERANCE:
                # the linearisation misled (a support or edge switch: the derivative is one-sided):
                # the axis points at the trust radius, derivative-free
                cands = _axis_points(best_x, np.flatnonzero(moving), radius, lo, hi)
                res = evaluator.run(cands)
                k = int(np.argmax(res.value))
            if res.value[k] > best_v + GAIN_TOLERANCE:
                best_x, best_v, best_i = cands[k], res.value[k], res.prediction(k)
                sensitivity = evaluator.sensitivity(best_i)
            else:
                radius *= SHRINK
            per_iteration = max(per_iteration, time.perf_counter() - now_t)
        if not math.isfinite(best_v) or iterations == 0:
            # no feasible point yet (fewer than three wheels down), or no derivative to start from
            # (tipping with the margin held at 0, fewer than two wheels): the box's axis points
            cands = _axis_points(x0, np.flatnonzero(moving), math.inf, lo, hi)
            res = evaluator.run(cands)
            k = int(np.argmax(res.value))
            if res.value[k] > best_v + GAIN_TOLERANCE or (math.isfinite(res.value[k]) and not math.isfinite(best_v)):
                best_x, best_v, best_i = cands[k], res.value[k], res.prediction(k)
        elapsed = time.perf_counter() - start
        if not math.isfinite(best_v):
            return Advice(status=AdviceStatus.INFEASIBLE, current=now, recommended=now, iterations=iterations,
                          evaluations=evaluator.evaluations, elapsed=elapsed,
                          reason=f"no configuration searched within the limits and a step of {req.max_step:g} rad "
                                 f"keeps {MIN_SUPPORT} wheels on the ground")
        cur_v = current.value[0]
        improved = (not math.isfinite(cur_v)) or best_v > cur_v + GAIN_TOLERANCE
        return Advice(status=AdviceStatus.IMPROVED if improved else AdviceStatus.ALREADY_BEST,
                      recommended=best_i if improved else now, current=now, iterations=iterations,
                      evaluations=evaluator.evaluations, elapsed=elapsed)


def _axis_points(x: np.ndarray, axis: np.ndarray, radius: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The 2 k points (2 k, 8) x +- radius e_j along the allowed joints j, clipped to the box."""
    k = axis.size
    cands = np.repeat(x[None], 2 * k, axis=0)
    cands[np.arange(k), axis] = np.minimum(x[axis] + radius, hi[axis])
    cands[k + np.arange(k), axis] = np.maximum(x[axis] - radius, lo[axis])
    return cands


def _lp_step(s: sens.MarginSensitivity, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, radius: float,
             moving: np.ndarray) -> np.ndarray | None:
    """The epigraph linear program's step d (8,) at x: maximise t with t <= m_k + g_k . d for
    every edge k of the support, d within the box and the trust radius (None if it fails)."""
    from scipy.optimize import linprog

    present = ~np.isnan(s.edge_margin)
    cols = np.flatnonzero(moving)
    if not present.any() or cols.size == 0:
        return None
    g = s.edge_jacobian[present][:, cols]                       # (E, k) m/rad
    m = s.edge_margin[present]                                  # (E,) m
    # variables [d (k), t]; minimise -t; t - g d <= m
    a_ub = np.column_stack([-g, np.ones(len(m))])
    bounds = [(max(lo[j] - x[j], -radius), min(hi[j] - x[j], radius)) for j in cols.tolist()] + [(None, None)]
    res = linprog(np.r_[np.zeros(cols.size), -1.0], A_ub=a_ub, b_ub=m, bounds=bounds, method="highs",
                  options={"presolve": False})             # a few rows: presolve costs more than it saves
    if res.status != 0 or res.x is None:
        return None
    d = np.zeros(8)
    d[cols] = res.x[:cols.size]
    return d


@dataclass
class _Results:
    """The model at K candidate configurations: joints (K, 8), value (K,) margin_min_per_weight
    (m; -inf where fewer than MIN_SUPPORT wheels or refused), failed (K,) and the reasons of
    refused ones, and the batch's inputs and outputs (None when refused; `rows` maps a candidate
    to its sample in them)."""

    joints: np.ndarray
    value: np.ndarray
    failed: np.ndarray
    reasons: list[str]
    parts: list[tuple[ModelInput, ModelOutput, int] | None]

    def prediction(self, k: int) -> Prediction:
        part = self.parts[k]
        assert part is not None
        inp, out, i = part
        if len(inp) > 1:
            inp, out = inp.sample(i), out.sample(i)
        return Prediction(joint_position=self.joints[k].copy(), attitude=out.attitude[0].copy(),
                          support=sp.support_name(out.support[0]), support_count=int(out.support_count[0]),
                          margin_min=float(out.margin_min[0]),
                          margin_min_per_weight=float(out.margin_min_per_weight[0]),
                          margin_min_edge=out.margin_min_edge_name(0), edge_margin=out.edge_margin[0].copy(),
                          model_input=inp, output=out)


def _value(out: ModelOutput) -> np.ndarray:
    """The objective (K,): margin_min_per_weight (m), -inf with fewer than MIN_SUPPORT wheels."""
    return np.where(out.support_count >= MIN_SUPPORT, out.margin_min_per_weight, -np.inf)


class _Evaluator:
    """The model at candidate configurations of one cycle (`base`: its one-sample input, hints
    restored): the attitude following the configuration, contact from geometry."""

    def __init__(self, model: RoverModel, base: ModelInput, tolerance: float) -> None:
        self.model, self.base, self.tolerance = model, base, tolerance
        self.evaluations = 0
        self._rest0: np.ndarray | None = None

    def _rest(self, joints: np.ndarray) -> np.ndarray:
        """[roll, pitch] (K, 2) of the rest pose at joints (K, 12) on the cycle's terrain."""
        k = joints.shape[0]
        b = self.base
        q = fr.joints_to_thesis_legs(joints).transpose(1, 2, 0)
        h = np.repeat(fr.wheels_from_physical(b.ground_height).T, k, axis=1)
        bz = np.repeat(fr.wheels_from_physical(b.slope_longitudinal).T, k, axis=1)
        roll, pitch, _, _ = rest_pose_soa(self.model.params, q, h, bz)
        return np.column_stack([roll, pitch])

    def _inputs(self, x: np.ndarray) -> ModelInput:
        k = x.shape[0]
        kw: dict[str, Any] = {f.name: (None if getattr(self.base, f.name) is None
                                       else np.repeat(getattr(self.base, f.name), k, axis=0))
                              for f in fields(self.base)}
        kw["joint_position"][:, :8] = x
        if self.base.attitude is not None:
            # the measured attitude plus the rest pose's change from the current configuration
            if self._rest0 is None:
                self._rest0 = self._rest(np.asarray(self.base.joint_position, float))[0]
            kw["attitude"][:, :2] += self._rest(kw["joint_position"]) - self._rest0
        return ModelInput(**kw)

    def run(self, x: np.ndarray) -> _Results:
        """The model at joints x (K, 8) (one batch; one sample at a time when the batch is refused)."""
        k = x.shape[0]
        self.evaluations += k
        try:
            with np.errstate(all="ignore"):
                inp = self._inputs(x)
                inp, out, _ = evaluate_with_contact_from_geometry(self.model, inp, self.tolerance)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            if k == 1:
                return _Results(x, np.array([-np.inf]), np.array([True]), [str(exc) or type(exc).__name__], [None])
            parts = [self.run(x[i:i + 1]) for i in range(k)]
            self.evaluations -= k
            return _Results(x, np.concatenate([p.value for p in parts]), np.concatenate([p.failed for p in parts]),
                            sum((p.reasons for p in parts), []), sum((p.parts for p in parts), []))
        value = _value(out)
        return _Results(x, value, np.zeros(k, bool), [""] * k, [(inp, out, i) for i in range(k)])

    def sensitivity(self, p: Prediction) -> sens.MarginSensitivity | None:
        """The exact edge-margin derivatives at a prediction (None when there are none)."""
        s = sens.margin_sensitivity(self.model, p.model_input, p.output)
        return s if s.valid else None

