"""The margin holds on every support (issue 11): the support polygon, the exact edge moments and
ALARM when the rover tips, stands on a knife-edge, on one wheel or is airborne.

Every expected edge moment here is computed INDEPENDENTLY of the code under test: the applied
load (the links' weights and d'Alembert loads) is Pinocchio's whole-body wrench (pin.rnea with
no contact force: universal wrench = - base wrench, test_pinocchio.py), the contact points
Pinocchio's frames, the hull a monotone-chain convex hull of the contacts projected onto the
support plane, and the moment about an edge the triple product (M - p_a x F) . e by hand.
The named states are /work/shared/cases/reproducers.json, copied to test/data/.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pinocchio  # noqa: F401  (pinned; a broken install must fail here, not skip)
import pytest

from rover_stability.criteria import peer_criteria as crit
from rover_stability.model import frames as fr
from rover_stability.model import kinematics as kin
from rover_stability.model import support as sp
from rover_stability.model.contact import ContactGeometry, balance_equations
from rover_stability.model.margins import ALARM, OK, LevelConfig, LevelMonitor
from rover_stability.model.reference import pinocchio_model as pm
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel
from rover_stability.model.rover_parameters import load_params

DATA = Path(__file__).parents[1] / "data" / "reproducers.json"
CASES = {c["name"]: c for c in json.loads(DATA.read_text())["cases"]}
#: Tolerance of a model edge moment against the independent one (N*m).
TOL = 1e-9


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def rpm(params):
    return pm.build_model(params)


@pytest.fixture(scope="module", params=["numba", "numpy"])
def model(request, params):
    return RoverModel(params, "physical", backend=request.param)


def case_input(name: str, **change) -> ModelInput:
    c = dict(CASES[name], **change)
    kw = {}
    for f in ("joint_position", "joint_velocity", "joint_acceleration", "ground_height", "slope_longitudinal",
              "slope_lateral", "contact_hint", "attitude", "angular_velocity", "angular_acceleration",
              "linear_acceleration"):
        v = c.get(f)
        kw[f] = None if v is None else np.array([v], dtype=np.uint8 if f == "contact_hint" else float)
    assert c["attitude_source"] == "given"
    return ModelInput(**kw)


# --- the independent computation ------------------------------------------------------------------
def pinocchio_load(rpm, inp: ModelInput, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(contact points (4, 3) REP 103, physical order; applied force, applied moment about the
    platform centre (3,) REP 103) of sample i, from Pinocchio alone."""
    q = fr.joints_to_thesis_legs(inp.joint_position[i])
    qd = fr.joints_to_thesis_legs(inp.joint_velocity[i])
    qdd = fr.joints_to_thesis_legs(inp.joint_acceleration[i])
    zero = np.zeros(3)
    w0 = zero if inp.angular_velocity is None else fr.vec_from_rep(inp.angular_velocity[i])
    wd0 = zero if inp.angular_acceleration is None else fr.vec_from_rep(inp.angular_acceleration[i])
    a0 = fr.vec_from_rep(inp.linear_acceleration[i])
    r = pm.rover_rnea(rpm, fr.attitude_from_rep(inp.attitude[i]), w0, wd0, a0, q, qd, qdd,
                      fr.wheels_from_physical(inp.slope_longitudinal[i]), np.zeros((4, 3)))
    contact = fr.vec_to_rep(r.contact)[fr.PHYSICAL_TO_THESIS]          # thesis legs -> physical order
    return contact, -fr.vec_to_rep(r.base_force), -fr.vec_to_rep(r.base_moment)


def support_normal(out: ModelOutput, i: int) -> np.ndarray:
    """The support plane's normal (REP 103): the normalised sum of the ground normals under the
    four wheels (the plane the polygon is seen in; the ground normals are the terrain input)."""
    nu = out.surface_normals[i].sum(axis=0)
    return nu / np.linalg.norm(nu)


def hull_edges(points: np.ndarray, wheels: list[int], nu: np.ndarray) -> list[tuple[int, int]]:
    """Edges (a, b) of the convex hull of points[wheels] seen along nu, directed clockwise (the
    inside on the right), by Andrew's monotone chain."""
    u = np.cross(nu, [1.0, 0.0, 0.0] if abs(nu[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(nu, u)
    pts = sorted(wheels, key=lambda w: (points[w] @ u, points[w] @ v))

    def turn(o, a, b):
        oa, ob = points[a] - points[o], points[b] - points[o]
        return (oa @ u) * (ob @ v) - (oa @ v) * (ob @ u)

    lower: list[int] = []
    upper: list[int] = []
    for w in pts:
        while len(lower) >= 2 and turn(lower[-2], lower[-1], w) <= 0:
            lower.pop()
        lower.append(w)
    for w in reversed(pts):
        while len(upper) >= 2 and turn(upper[-2], upper[-1], w) <= 0:
            upper.pop()
        upper.append(w)
    ccw = lower[:-1] + upper[:-1]                                  # counter-clockwise about nu
    cw = ccw[::-1]
    return [(cw[k], cw[(k + 1) % len(cw)]) for k in range(len(cw))]


def edge_moment(contact: np.ndarray, F: np.ndarray, M: np.ndarray, a: int, b: int) -> float:
    """The moment of the applied load about the line p_a -> p_b (right-hand rule)."""
    e = (contact[b] - contact[a]) / np.linalg.norm(contact[b] - contact[a])
    return float((M - np.cross(contact[a], F)) @ e)


def independent_edges(rpm, inp: ModelInput, i: int, out: ModelOutput,
                      load: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> dict[str, float]:
    """Pair name -> the moment about that edge of the support polygon (positive = restoring),
    for the wheels not hinted NO_CONTACT; a two-wheel line gives minus its absolute moment.
    load: pinocchio_load of the sample (computed if None)."""
    contact, F, M = pinocchio_load(rpm, inp, i) if load is None else load
    wheels = [w for w in range(4) if inp.contact_hint[i, w] != 2]
    if len(wheels) < 2:
        return {}
    if len(wheels) == 2:
        a, b = wheels
        return {f"{fr.WHEELS[a]}-{fr.WHEELS[b]}": -abs(edge_moment(contact, F, M, a, b))}
    edges = {}
    for a, b in hull_edges(contact, wheels, support_normal(out, i)):
        lo, hi = min(a, b), max(a, b)
        edges[f"{fr.WHEELS[lo]}-{fr.WHEELS[hi]}"] = edge_moment(contact, F, M, a, b)
    return edges


def model_edges(out: ModelOutput, i: int) -> dict[str, float]:
    return {name: float(m) for name, m in zip(sp.PAIR_NAMES, out.edge_margin[i]) if not math.isnan(m)}


def balanced(inp: ModelInput, out: ModelOutput, i: int) -> bool:
    """Whether a non-negative distribution N >= 0 (zero on hinted-off wheels) solves the support
    plane's balance equations A N = b, by enumerating the basic solutions (an LP is feasible iff
    one of its basic solutions is: at most three non-zero forces), each by least squares."""
    geo = ContactGeometry(p=fr.vec_from_rep(out.contact_points[i:i + 1])[:, fr.PHYSICAL_TO_THESIS],
                          n=fr.vec_from_rep(out.surface_normals[i:i + 1])[:, fr.PHYSICAL_TO_THESIS],
                          F=fr.vec_from_rep(out.applied_force[i:i + 1]), M=fr.vec_from_rep(out.applied_moment[i:i + 1]))
    A, b, length = (x[0] for x in balance_equations(geo))
    allowed = [fr.PHYSICAL_TO_THESIS[w] for w in range(4) if inp.contact_hint[i, w] != 2]
    scale = np.array([1.0, 1.0 / length, 1.0 / length])             # weigh moments by the length
    W = out.weight
    subsets = [()] + [(w,) for w in allowed] + [(a, c) for k, a in enumerate(allowed) for c in allowed[k + 1:]]
    subsets += [tuple(s) for s in _triples(allowed)]
    for s in subsets:
        if not s:
            res = -b
            x = np.zeros(0)
        else:
            x = np.linalg.lstsq(A[:, list(s)] * scale[:, None], b * scale, rcond=None)[0]
            res = A[:, list(s)] @ x - b
        if np.all(x >= -1e-9 * W) and np.all(np.abs(res * scale) <= 1e-7 * W):
            return True
    return False


def _triples(w: list[int]) -> list[tuple[int, int, int]]:
    return [(w[i], w[j], w[k]) for i in range(len(w)) for j in range(i + 1, len(w)) for k in range(j + 1, len(w))]


def level_of(out: ModelOutput, i: int) -> int:
    """The level a fresh monitor gives sample i (thresholds and `reached`, no hysteresis)."""
    return LevelMonitor(LevelConfig()).update(0.0, float(out.margin_min_per_weight[i]), bool(out.reached()[i]))


# --- the named states ---------------------------------------------------------------------------
def test_reproducers_copied_from_shared() -> None:
    assert {"A", "B", "C", "F", "G"} <= set(CASES)


@pytest.mark.parametrize("name, support, edges", [
    ("A", "rf+rr+lf", {"rf-rr", "rf-lf", "rr-lf"}),
    ("B", "rf+rr+lf+lr", {"rf-rr", "rf-lf", "rr-lr", "lf-lr"}),
    ("C", "rf+rr+lf+lr", {"rf-rr", "rf-lf", "rr-lr", "lf-lr"}),
    ("F", "", set()),
    ("G", "rf+rr+lf+lr", {"rr-lf", "rr-lr", "lf-lr"}),
])
def test_named_state_edges_are_the_independent_moments(model, rpm, name, support, edges) -> None:
    if name == "G":
        model = beyond_limits(model)
    inp = case_input(name)
    out = model.evaluate(inp)
    assert sp.support_name(out.support[0]) == support
    got, ref = model_edges(out, 0), independent_edges(rpm, inp, 0, out)
    assert set(got) == edges == set(ref)
    for e in edges:
        assert got[e] == pytest.approx(ref[e], abs=TOL), e
    np.testing.assert_allclose(out.edge_margin_per_weight, out.edge_margin / out.weight, rtol=1e-15)
    assert out.edge_count[0] == len(edges)


def test_a_lifted_wheel_tips_over_the_diagonal(model, rpm) -> None:
    """A: LR hinted off, a = (0.3, -0.3, 0): the triangle's diagonal RR-LF is destabilising."""
    inp = case_input("A")
    out = model.evaluate(inp)
    ref = independent_edges(rpm, inp, 0, out)
    assert ref["rr-lf"] == pytest.approx(-1.197, abs=5e-4)             # the issue's figure
    assert out.margin_min[0] == pytest.approx(ref["rr-lf"], abs=TOL)
    assert out.margin_min_edge_name(0) == "rr-lf" and out.min_edge[0] == sp.NO_EDGE
    assert out.tipping[0] and not balanced(inp, out, 0)
    assert out.reached()[0] and level_of(out, 0) == ALARM
    assert out.alarm_reason(0).startswith("tipping about the rr-lf edge")
    # the fixed sides: front and right are edges, rear and left are not
    assert not np.isnan(out.margin[0, [0, 3]]).any() and np.isnan(out.margin[0, [1, 2]]).all()
    assert np.isnan(out.critical_moments[0, [1, 2]]).all()


def test_one_wheel_off_at_rest_is_a_knife_edge(model, rpm) -> None:
    """A at rest: the centre of mass lies on the RR-LF diagonal (margin 0): ALARM, never OK."""
    inp = case_input("A", linear_acceleration=[0.0, 0.0, 0.0])
    out = model.evaluate(inp)
    ref = independent_edges(rpm, inp, 0, out)
    assert abs(ref["rr-lf"]) < 1e-9 and abs(out.edge_margin[0, 5]) < 1e-9
    assert out.edge_margin[0, 5] == pytest.approx(ref["rr-lf"], abs=TOL)
    assert out.reached()[0] and level_of(out, 0) == ALARM


def test_b_four_wheels_tipping_about_the_front(model, rpm) -> None:
    inp = case_input("B")
    out = model.evaluate(inp)
    ref = independent_edges(rpm, inp, 0, out)
    assert ref["rf-lf"] == pytest.approx(-2.89, abs=5e-3)
    assert out.margin[0, 0] == pytest.approx(ref["rf-lf"], abs=TOL)    # FRONT = rf-lf
    assert out.margin_min_edge_name(0) == "rf-lf" and out.min_edge[0] == 0
    assert out.tipping[0] and not balanced(inp, out, 0)
    assert out.reached()[0] and level_of(out, 0) == ALARM


def test_c_non_coplanar_contacts(model, rpm) -> None:
    """C: balanced, but the exact moment about the front edge is destabilising: ALARM."""
    inp = case_input("C")
    out = model.evaluate(inp)
    ref = independent_edges(rpm, inp, 0, out)
    assert ref["rf-lf"] == pytest.approx(-0.305, abs=5e-4)
    assert out.margin_min[0] == pytest.approx(ref["rf-lf"], abs=TOL)
    assert not out.tipping[0] and balanced(inp, out, 0)
    assert out.reached()[0] and level_of(out, 0) == ALARM


def test_f_no_support_and_the_knife_edge(model) -> None:
    out = model.evaluate(case_input("F"))
    assert out.support_count[0] == 0 and out.edge_count[0] == 0 and out.tipping[0]
    assert out.margin_min[0] <= 0 and np.isnan(out.margin[0]).all() and out.margin_min_edge[0] == sp.NO_EDGE
    assert out.alarm_reason(0) == "airborne" and level_of(out, 0) == ALARM
    one = model.evaluate(case_input("F", contact_hint=[1, 2, 2, 2]))
    assert one.alarm_reason(0) == "no support: 1 wheel" and level_of(one, 0) == ALARM
    # two diagonal wheels hinted off (RR and LF): a knife-edge on the RF-LR line
    two = model.evaluate(case_input("F", contact_hint=[0, 2, 2, 0]))
    assert two.alarm_reason(0) == "knife-edge support rf-lr" and level_of(two, 0) == ALARM
    assert two.edge_count[0] == 1 and two.margin_min[0] <= 0


def beyond_limits(model: RoverModel) -> RoverModel:
    """The same model without joint limits (for named states outside the default limits)."""
    from dataclasses import replace

    from rover_stability.model.rover_parameters import continuous_joint_limits

    return RoverModel(replace(model.params, joint_limits=continuous_joint_limits()), model.convention,
                      backend=model.backend)


def test_g_non_convex_footprint_is_stable(model, rpm) -> None:
    """G: RF's contact lies inside the triangle LF-RR-LR: the polygon is that triangle, the
    rover at rest cannot tip, and the peer criteria (same polygon) agree. (G's conjunctionals at
    -30 deg are outside the default joint limits: the model is given continuous ones.)"""
    model = beyond_limits(model)
    inp = case_input("G")
    out = model.evaluate(inp)
    assert not out.tipping[0] and (out.edge_margin[0][~np.isnan(out.edge_margin[0])] > 0).all()
    assert out.margin_min_per_weight[0] == pytest.approx(0.0067, abs=1e-4)
    assert not out.reached()[0]
    peers = crit.criteria(out, crit.support_from_hint(inp.contact_hint))
    assert peers.force_angle_min[0] == pytest.approx(1.47, abs=0.01)
    assert peers.static_margin_min[0] == pytest.approx(0.0067, abs=1e-4)
    assert 0 < peers.energy_margin_min[0] < 3e-4
    assert peers.dynamic_margin_min[0] == pytest.approx(0.0067, abs=1e-4)
    # the dynamic margin is the edge moment per weight of the same edges (one polygon)
    hull_pairs = {tuple(sorted(e)) for e in peers.edge_wheels[0].tolist()}
    assert hull_pairs == {(1, 2), (1, 3), (2, 3)}
    assert peers.dynamic_margin_min[0] == pytest.approx(out.margin_min_per_weight[0], abs=1e-12)
    # the batch path of the criteria (N > 1) gives the same
    two = crit.criteria(ModelOutput(**{k: (v if k in ("weight", "convention") else np.concatenate([v, v]))
                                       for k, v in out.__dict__.items()}),
                        crit.support_from_hint(np.concatenate([inp.contact_hint] * 2)))
    np.testing.assert_allclose(two.static_margin[0], peers.static_margin[0], atol=1e-15)


def test_thesis_convention_keeps_the_listing_margins(params) -> None:
    """The thesis convention keeps its four critical-moment margins (chapter 5); the support
    polygon's edges are reported beside them."""
    inp = case_input("A")
    out = RoverModel(params, "thesis").evaluate(inp)
    assert not np.isnan(out.margin).any()
    assert out.margin_min[0] == out.margin[0].min()
    assert out.alarm_reason(0) == ""
    assert set(model_edges(out, 0)) == {"rf-rr", "rf-lf", "rr-lf"}


# --- random non-symmetric states ------------------------------------------------------------------
def random_input(seed: int, n: int) -> ModelInput:
    """Seeded random states: every joint uniform within config/rover.yaml's joint limits (the
    wheels' angle in [-pi, pi]), joint rates, ground heights +-0.1 m, slopes +-15 deg,
    roll and pitch +-25 deg (yaw 0: the loads do not depend on it, and Pinocchio's frame is then
    the model's), accelerations +-3 m/s^2, angular rates, random hints."""
    rng = np.random.default_rng(seed)
    q = np.zeros((n, 12))
    limits = load_params().joint_limits                      # within the rover's joint limits
    finite = np.isfinite(limits).all(axis=1)
    q[:, finite] = rng.uniform(limits[finite, 0], limits[finite, 1], (n, int(finite.sum())))
    q[:, ~finite] = rng.uniform(-math.pi, math.pi, (n, int((~finite).sum())))     # the wheels
    deg15, deg25 = math.radians(15), math.radians(25)
    hint = rng.choice(np.array([0, 1, 2], np.uint8), size=(n, 4), p=[0.45, 0.35, 0.2])
    return ModelInput(
        joint_position=q, joint_velocity=rng.normal(0, 0.5, (n, 12)), joint_acceleration=rng.normal(0, 1.0, (n, 12)),
        ground_height=rng.uniform(-0.1, 0.1, (n, 4)), slope_longitudinal=rng.uniform(-deg15, deg15, (n, 4)),
        slope_lateral=rng.uniform(-deg15, deg15, (n, 4)), contact_hint=hint,
        attitude=np.column_stack([rng.uniform(-deg25, deg25, n), rng.uniform(-deg25, deg25, n), np.zeros(n)]),
        angular_velocity=rng.uniform(-0.5, 0.5, (n, 3)), angular_acceleration=rng.uniform(-1.0, 1.0, (n, 3)),
        linear_acceleration=rng.uniform(-3.0, 3.0, (n, 3)))


def valid_states(model: RoverModel, inp: ModelInput) -> tuple[ModelInput, ModelOutput]:
    """The draws whose geometry the model accepts (contact.check_geometry: front contacts ahead
    of rear ones, left ones left of right ones, none coincident; legs crossed otherwise), and
    their outputs, in one batch."""
    p = kin.leg_frames(model.params, fr.joints_to_thesis_legs(inp.joint_position),
                       fr.wheels_from_physical(inp.slope_longitudinal), fr.attitude_from_rep(inp.attitude)).contact
    y, z = p[..., 1], p[..., 2]                                      # thesis axes: y forward, z left
    d = p[:, :, None] - p[:, None]
    dist = np.linalg.norm(d, axis=-1) + np.eye(4) * 1.0
    keep = ((y[:, 0] > y[:, 1]) & (y[:, 2] > y[:, 3]) & (np.minimum(z[:, 0], z[:, 1]) > np.maximum(z[:, 2], z[:, 3]))
            & (dist.min(axis=(1, 2)) >= 1e-6))
    good = ModelInput(**{k: (None if v is None else v[keep]) for k, v in inp.__dict__.items()})
    return good, model.evaluate(good)


def test_random_states_never_ok_with_a_destabilising_edge(params, rpm) -> None:
    model = RoverModel(params, "physical")
    inp, out = valid_states(model, random_input(20261217, 2400))
    n = len(inp)
    assert n > 500, n
    counts = {"tipping": 0, "few": 0, "ok": 0, "positive": 0}
    for i in range(n):
        load = pinocchio_load(rpm, inp, i)
        np.testing.assert_allclose(out.contact_points[i], load[0], atol=1e-12)     # the same frame
        ref = independent_edges(rpm, inp, i, out, load)
        got = model_edges(out, i)
        assert set(got) == set(ref), (i, got, ref)
        for e, m in ref.items():
            assert got[e] == pytest.approx(m, abs=TOL), (i, e)
        level = level_of(out, i)
        if out.margin_min[i] > 0:
            counts["positive"] += 1
            assert ref and min(ref.values()) > 0, (i, ref)             # every edge restoring
        if level == OK:
            counts["ok"] += 1
            assert len(ref) >= 3 and min(ref.values()) > 0, (i, ref)
        tipping = not balanced(inp, out, i)
        assert bool(out.tipping[i]) == tipping, i                      # no non-negative distribution
        if tipping:
            counts["tipping"] += 1
            assert level == ALARM and out.margin_min[i] <= 0, i
        if int(out.support_count[i]) < 3:
            counts["few"] += 1
            assert level == ALARM and out.margin_min[i] <= 0 and out.alarm_reason(i), i
    # the draws exercise every branch
    assert min(counts.values()) > 20, counts
    assert set(out.support_count.tolist()) == {0, 1, 2, 3, 4}


def test_margins_do_not_depend_on_the_load_distribution(model) -> None:
    """D: flat, a = (3, -3, 0). The minimum-norm distribution unloads RF, (0, 0.309, 6.598,
    36.653) N; (0.309, 0, 6.289, 36.962) N balances the load equally. The moment the ground must
    supply about each edge (by hand from either distribution: minus the other wheels' normal
    forces' moment about the edge line) is the edge margin, the same for both."""
    inp = case_input("D")
    out = model.evaluate(inp)
    np.testing.assert_allclose(out.normal_force[0], [0.0, 0.309, 6.598, 36.653], atol=5e-4)
    assert not out.in_contact[0, 0] and not out.tipping[0]
    shift = out.normal_force[0] + np.array([1.0, -1.0, -1.0, 1.0]) * out.normal_force[0, 1]
    np.testing.assert_allclose(shift, [0.309, 0.0, 6.289, 36.962], atol=5e-4)
    p, n = out.contact_points[0], out.surface_normals[0]
    for N in (out.normal_force[0], shift):
        f = N[:, None] * n
        # both balance: the ground forces cancel the applied load along the normal and in moment
        assert abs(f.sum(axis=0)[2] + out.applied_force[0, 2]) < 1e-9
        for k, (a, b) in enumerate(sp.PAIRS.tolist()):
            if np.isnan(out.edge_margin[0, k]):
                continue
            e = (p[b] - p[a]) / np.linalg.norm(p[b] - p[a])
            others = [w for w in range(4) if w not in (a, b)]
            side = np.cross(p[others[0]] - p[a], e) @ np.array([0.0, 0.0, 1.0])
            e = e if side > 0 else -e                                   # the others on the right
            ground = sum(np.cross(p[w] - p[a], f[w]) @ e for w in others)
            assert out.edge_margin[0, k] == pytest.approx(-ground, abs=1e-9), sp.PAIR_NAMES[k]


def test_messages_carry_the_support_polygon(params) -> None:
    """StabilityMargin and CriticalMoments of reproducer A (the one mapping the node and evaluate
    use), serialised with rosbags from the .msg definitions."""
    from types import SimpleNamespace

    from rover_stability.bag.typestore import typestore
    from rover_stability.results import messages as msgs

    out = RoverModel(params, "physical").evaluate(case_input("A"))
    from rover_stability.pipeline.reasons import Reason, ReasonCode

    result = SimpleNamespace(output=out, level=ALARM, reason=out.alarm_reason(0), time_to_tip=0.0, criteria=None,
                             reasons=(Reason(ReasonCode.TIPPING, "rr-lf"),))
    fields = dict(msgs.cycle_fields(result, 1_000_000_123, "physical"))
    margin, cm = fields["margin"], fields["critical_moments"]
    assert margin["edge_names"] == ["rf-lf", "rf-rr", "rr-lf"]                 # PAIRS order
    np.testing.assert_array_equal(margin["edge_margin"], out.edge_margin[0][[0, 3, 5]])
    np.testing.assert_array_equal(margin["edge_margin_per_weight"], out.edge_margin_per_weight[0][[0, 3, 5]])
    assert (margin["margin_min_edge"], margin["min_edge"], margin["min_edge_name"]) == ("rr-lf", 255, "rr-lf")
    assert margin["support"] == "rf+rr+lf" and margin["tipping"] is True
    assert margin["reason"].startswith("tipping about the rr-lf edge")
    assert (margin["reason_code"], margin["reason_edge"]) == (4, "rr-lf")       # REASON_TIPPING
    assert math.isnan(margin["margin"][1]) and math.isnan(margin["margin"][2])     # rear, left: no edges
    assert cm["edge_names"] == margin["edge_names"] and cm["margin_min"] == margin["margin_min"]
    assert math.isnan(cm["rear"]) and math.isnan(cm["left"]) and not math.isnan(cm["front"])
    assert (cm["margin_min_edge"], cm["level"], cm["reason"]) == ("rr-lf", ALARM, margin["reason"])
    store = typestore()
    for key in ("margin", "critical_moments"):
        msgtype = msgs.OUTPUT_TOPICS[key][1]
        raw = store.serialize_cdr(msgs.to_rosbags(store, msgtype, fields[key]), msgtype)
        back = store.deserialize_cdr(raw, msgtype)
        assert list(back.edge_names) == margin["edge_names"]
    stale = SimpleNamespace(output=None, level=3, reason="stale", time_to_tip=math.nan,
                            reasons=(Reason(ReasonCode.IMU_STALE, "", 0.25, 0.2),))
    unknown = dict(msgs.cycle_fields(stale, 1, "physical"))["margin"]
    assert unknown["edge_names"] == [] and unknown["support"] == "" and unknown["tipping"] is False
    assert (unknown["reason_code"], unknown["reason_edge"], unknown["reason_value"]) == (32, "", 0.25)


@pytest.mark.parametrize("convention", ["physical", "thesis"])
def test_step_equals_evaluate_on_every_support(params, convention) -> None:
    """The one-sample path (RoverModel.step, the node's) gives the batch's support fields, over
    random states with every support size."""
    from dataclasses import fields

    model = RoverModel(params, convention)
    inp, out = valid_states(model, random_input(7, 1200))
    assert set(out.support_count.tolist()) == {0, 1, 2, 3, 4}
    names = [f.name for f in fields(ModelOutput) if f.name not in ("weight", "convention")]
    steps = [model.step(inp.sample(i)) for i in range(len(inp))]
    for name in names:
        b = getattr(out, name)
        for one in steps:
            a = getattr(one, name)
            assert a.dtype == b.dtype and a.shape == (1,) + b.shape[1:] and a.flags.c_contiguous, name
        a = np.concatenate([getattr(one, name) for one in steps])
        np.testing.assert_allclose(a.astype(float), b.astype(float), rtol=0, atol=1e-12 * out.weight, err_msg=name)


def test_batch_levels_never_ok_with_a_destabilising_edge(params) -> None:
    """The level policy (pipeline.level_policy.decide: the one implementation, over all samples
    at once) on the random states, every cycle restarted (a fresh monitor each): the level of a fresh
    LevelMonitor on the sample (level_of), and never OK while an edge of the support polygon has
    a non-restoring moment, the rover tips or fewer than three wheels may carry load."""
    from rover_stability.pipeline import level_policy
    from rover_stability.pipeline.config import PipelineConfig

    model = RoverModel(params, "physical")
    inp, out = valid_states(model, random_input(20261218, 1200))
    n = len(inp)
    peers = crit.criteria(out, crit.support_from_hint(inp.contact_hint))
    restart = np.ones(n, dtype=bool)                    # every cycle after an UNKNOWN one
    policy, _ = level_policy.decide(np.arange(0, 2 * n, 2, dtype=np.int64) * 50_000_000, out, peers, restart,
                                    level_policy.PolicyState(), PipelineConfig())
    got = policy.level
    counts = {"ok": 0, "alarm": 0}
    for i in range(n):
        assert got[i] == level_of(out, i), i
        row = out.edge_margin[i]                         # (6,) by pair, NaN where no edge
        edges = row[~np.isnan(row)]
        assert edges.size == int(out.edge_count[i]), i
        if got[i] == OK:
            counts["ok"] += 1
            assert int(out.support_count[i]) >= 3 and not out.tipping[i] and (edges > 0).all(), (i, edges)
        if int(out.support_count[i]) < 3 or out.tipping[i] or not (edges > 0).all():
            counts["alarm"] += int(got[i] == ALARM)
            assert got[i] != OK, i
    assert min(counts.values()) > 20, counts
    assert all(policy.reasons(j) for j in range(n) if got[j] != OK)   # every non-OK cycle says why
    from rover_stability.pipeline.reference import level_policy as reference  # the plain oracle, cycle by cycle
    expected = reference.decide(np.arange(0, 2 * n, 2, dtype=np.int64) * 50_000_000, out, peers, restart,
                                reference.initial_state(PipelineConfig()), PipelineConfig())
    assert got.tolist() == expected.level and policy.support.tolist() == expected.support
    np.testing.assert_array_equal(policy.time_to_tip, expected.time_to_tip)
