"""Peer stability criteria and time to tip (rover_stability.criteria.peer_criteria), against hand computations.

Independent expected values: a rigid box on an incline (closed forms for every criterion), a box
under a forward acceleration and under a pure couple, the real model on a static rover (level
Conf_0, and rolled by the IMU attitude up to its hand-computed tipping angle), synthetic margins
for the time to tip.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from model_helpers import params, run, static_input

from rover_stability.criteria.peer_criteria import (
    EDGE_WHEELS,
    CriteriaOutput,
    TimeToTip,
    TimeToTipConfig,
    criteria,
    edge_wheels,
    energy_margin_threshold,
    force_angle_threshold,
    support_from_hint,
    warn_early,
)
from rover_stability.model import frames as fr
from rover_stability.model.attitude import HINT_CONTACT, HINT_NO_CONTACT
from rover_stability.model.frames import EDGES
from rover_stability.model.rover_model import RoverModel

FRONT, REAR, LEFT, RIGHT = 0, 1, 2, 3
RF, RR, LF, LR = 0, 1, 2, 3
G = 9.81


@dataclass
class Loads:
    """A lightweight CriteriaInput."""

    contact_points: np.ndarray
    centre_of_mass: np.ndarray
    applied_force: np.ndarray
    applied_moment: np.ndarray
    weight: float


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def box(R: np.ndarray, a: float = 0.3, b: float = 0.2, h: float = 0.25, mass: float = 10.0,
        origin_above_com: float = 0.07, accel: np.ndarray | None = None,
        couple: np.ndarray | None = None) -> Loads:
    """A rigid box standing on four contacts (half length a, half track b, centre of mass h above
    the contact plane), rotated by R into the gravity-aligned frame. The platform centre (origin)
    sits origin_above_com above the centre of mass along the box's z axis, so the applied moment
    about the origin is not zero. accel: the centre of mass's acceleration (m/s^2, world) giving the
    d'Alembert force -m a; couple: an extra applied couple (N*m, world)."""
    body = np.array([[a, -b, -h], [-a, -b, -h], [a, b, -h], [-a, b, -h]])   # RF, RR, LF, LR
    com_body = np.zeros(3)
    off = np.array([0.0, 0.0, origin_above_com])
    P = (body - off) @ R.T
    c = (com_body - off) @ R.T
    W = mass * G
    F = np.array([0.0, 0.0, -W])
    if accel is not None:
        F = F - mass * np.asarray(accel, float)
    M = np.cross(c, F)
    if couple is not None:
        M = M + np.asarray(couple, float)
    return Loads(P[None], c[None], F[None], M[None], W)


def stack(samples: list[Loads]) -> Loads:
    return Loads(np.concatenate([s.contact_points for s in samples]),
                 np.concatenate([s.centre_of_mass for s in samples]),
                 np.concatenate([s.applied_force for s in samples]),
                 np.concatenate([s.applied_moment for s in samples]), samples[0].weight)


# ----------------------------------------------------------------------------- geometry

def test_edges_pair_the_wheels_as_contact_py_does() -> None:
    # front = RF + LF, rear = RR + LR, left = LF + LR, right = RF + RR (physical labels)
    assert EDGES == fr.EDGES
    pairs = [set(map(int, p)) for p in EDGE_WHEELS]
    assert pairs == [{RF, LF}, {RR, LR}, {LF, LR}, {RF, RR}]
    # the axes run clockwise seen from above: LF -> RF -> RR -> LR -> LF
    assert [tuple(map(int, p)) for p in EDGE_WHEELS] == [(LF, RF), (RR, LR), (LR, LF), (RF, RR)]


def test_edge_wheels_for_shrinking_support() -> None:
    sup = np.array([[1, 1, 1, 1], [1, 1, 1, 0], [1, 0, 1, 1], [0, 1, 0, 1], [1, 0, 0, 0]], bool)
    ew = edge_wheels(sup)
    assert ew[0].tolist() == [[LF, RF], [RR, LR], [LR, LF], [RF, RR]]
    # LR off: the triangle RF, RR, LF; REAR and LEFT both become the diagonal RR -> LF
    assert ew[1].tolist() == [[LF, RF], [RR, LF], [RR, LF], [RF, RR]]
    # RR off: REAR and RIGHT become RF -> LR
    assert ew[2].tolist() == [[LF, RF], [RF, LR], [LR, LF], [RF, LR]]
    # rear pair only: the segment in both directions
    assert {tuple(x) for x in ew[3].tolist()} == {(RR, LR), (LR, RR)}
    assert np.all(ew[4] == -1)


def test_support_from_hint() -> None:
    hint = np.array([[HINT_CONTACT, HINT_NO_CONTACT, 0, HINT_CONTACT]], np.uint8)
    assert support_from_hint(hint).tolist() == [[True, False, True, True]]


# ----------------------------------------------------------------------------- box on an incline

A_, B_, H_ = 0.3, 0.2, 0.25
ROLL_TIP = math.atan(B_ / H_)     # tipping over the right edge (right side down for roll > 0)
PITCH_TIP = math.atan(A_ / H_)    # tipping over the front edge (nose down for pitch > 0)


@pytest.mark.parametrize("alpha", [0.0, 0.1, 0.3, 0.5, ROLL_TIP - 1e-3, ROLL_TIP, ROLL_TIP + 1e-3, 0.9])
def test_box_rolled_on_an_incline_closed_forms(alpha: float) -> None:
    # roll by alpha about x: +y (left) side up, so the rover tips over its RIGHT edge at
    # alpha = atan(b / h). Right edge, in its cross-section: the centre of mass is at lateral
    # distance y' = b cos(alpha) - h sin(alpha) inside the edge and z' = b sin(alpha) + h cos(alpha)
    # above it.
    box_ = box(rot_x(alpha))
    c = criteria(box_)
    y_ = B_ * math.cos(alpha) - H_ * math.sin(alpha)
    z_ = B_ * math.sin(alpha) + H_ * math.cos(alpha)
    r = math.hypot(B_, H_)
    assert c.static_margin[0, RIGHT] == pytest.approx(y_, abs=1e-12)
    assert c.dynamic_margin[0, RIGHT] == pytest.approx(y_, abs=1e-12)           # level edge, at rest
    assert c.energy_margin[0, RIGHT] == pytest.approx(math.copysign(r - z_, y_), abs=1e-12)
    assert c.force_angle_angle[0, RIGHT] == pytest.approx(ROLL_TIP - alpha, abs=1e-12)
    assert c.force_angle[0, RIGHT] == pytest.approx((ROLL_TIP - alpha) * box_.weight, abs=1e-9)
    # the front edge is inclined by alpha (psi): horizontal distance a, moment W a cos(alpha),
    # rise sqrt(a^2 + h^2) cos(alpha) - h cos(alpha)
    assert c.static_margin[0, FRONT] == pytest.approx(A_, abs=1e-12)
    assert c.dynamic_margin[0, FRONT] == pytest.approx(A_ * math.cos(alpha), abs=1e-12)
    assert c.energy_margin[0, FRONT] == pytest.approx((math.hypot(A_, H_) - H_) * math.cos(alpha), abs=1e-12)
    assert c.force_angle_angle[0, FRONT] == pytest.approx(math.atan(A_ / H_), abs=1e-12)
    # the high side: b cos + h sin
    assert c.static_margin[0, LEFT] == pytest.approx(B_ * math.cos(alpha) + H_ * math.sin(alpha), abs=1e-12)


def test_box_criteria_reach_zero_exactly_at_the_tipping_angle() -> None:
    # tipping angle by hand: atan(half track / height) for roll, atan(half length / height) for pitch
    for R, _tip, edge in ((rot_x(ROLL_TIP), ROLL_TIP, RIGHT), (rot_y(PITCH_TIP), PITCH_TIP, FRONT)):
        c = criteria(box(R))
        for name in ("static_margin", "energy_margin", "dynamic_margin", "force_angle"):
            assert abs(getattr(c, name)[0, edge]) < 1e-12 * (100 if name == "force_angle" else 1), name
            assert getattr(c, name + "_min")[0] == pytest.approx(0.0, abs=1e-9)
    # and change sign across it
    below = criteria(box(rot_x(ROLL_TIP - 1e-6)))
    above = criteria(box(rot_x(ROLL_TIP + 1e-6)))
    for name in ("static_margin", "energy_margin", "dynamic_margin", "force_angle"):
        assert getattr(below, name)[0, RIGHT] > 0 > getattr(above, name)[0, RIGHT]


def test_box_pitched_nose_down_tips_forward() -> None:
    # rot_y(+pitch) takes +x toward -z: the nose goes down (REP 103 pitch > 0)
    c = criteria(box(rot_y(0.4)))
    x_ = A_ * math.cos(0.4) - H_ * math.sin(0.4)
    assert c.static_margin[0, FRONT] == pytest.approx(x_, abs=1e-12)
    assert c.static_margin[0, REAR] == pytest.approx(A_ * math.cos(0.4) + H_ * math.sin(0.4), abs=1e-12)
    assert np.argmin(c.static_margin[0]) == FRONT


def test_level_box_all_criteria_agree_at_rest() -> None:
    c = criteria(box(np.eye(3)))
    np.testing.assert_allclose(c.static_margin[0], [A_, A_, B_, B_], atol=1e-12)
    np.testing.assert_allclose(c.dynamic_margin[0], c.static_margin[0], atol=1e-12)
    np.testing.assert_allclose(c.energy_margin[0], np.hypot([A_, A_, B_, B_], H_) - H_, atol=1e-12)
    np.testing.assert_allclose(c.force_angle_angle[0], np.arctan(np.array([A_, A_, B_, B_]) / H_), atol=1e-12)


# ----------------------------------------------------------------------------- dynamics

@pytest.mark.parametrize("ax", [0.0, 2.0, G * A_ / H_ - 1e-9, G * A_ / H_, G * A_ / H_ + 0.5, 15.0])
def test_forward_acceleration_tips_the_box_backwards_but_not_its_static_margin(ax: float) -> None:
    # d'Alembert: -m a at the centre of mass, h above the ground, tips the box backwards about its
    # rear edge when m a h > m g a_half, i.e. at a = g a_half / h, with the centre of mass inside.
    m = 10.0
    b = box(np.eye(3), mass=m, accel=np.array([ax, 0.0, 0.0]))
    c = criteria(b)
    dsm_rear = A_ - ax * H_ / G                         # (W a_half - m a h) / W
    assert c.dynamic_margin[0, REAR] == pytest.approx(dsm_rear, abs=1e-12)
    assert c.dynamic_margin[0, FRONT] == pytest.approx(A_ + ax * H_ / G, abs=1e-12)
    theta = math.atan(A_ / H_) - math.atan(ax / G)      # angle between (-m a, -m g) and the rear axis normal
    assert c.force_angle_angle[0, REAR] == pytest.approx(theta, abs=1e-12)
    assert c.force_angle[0, REAR] == pytest.approx(theta * m * math.hypot(G, ax), abs=1e-9)
    # geometric criteria do not see it
    assert c.static_margin[0, REAR] == pytest.approx(A_, abs=1e-12)
    assert c.energy_margin[0, REAR] == pytest.approx(math.hypot(A_, H_) - H_, abs=1e-12)
    if abs(ax - G * A_ / H_) < 1e-6:
        assert abs(c.dynamic_margin[0, REAR]) < 1e-9 and abs(c.force_angle[0, REAR]) < 1e-7


def test_a_pure_couple_enters_dsm_and_the_force_angle_effective_force() -> None:
    # a couple tau about -y (nose up, tipping backwards about the rear edge, whose clockwise axis
    # RR -> LR is +y) lowers the rear DSM by tau / W; at tau = W a_half the rear edge is critical and
    # the force-angle measure, through its couple-equivalent force f_n, is zero with it.
    W = 10.0 * G
    for tau in (0.0, 0.3 * W * A_, W * A_, 1.4 * W * A_):
        c = criteria(box(np.eye(3), couple=np.array([0.0, -tau, 0.0])))
        assert c.dynamic_margin[0, REAR] == pytest.approx(A_ - tau / W, abs=1e-12)
        assert c.dynamic_margin[0, FRONT] == pytest.approx(A_ + tau / W, abs=1e-12)
        # f* = (0, 0, -W) + f_n, f_n = (l^ x n) / |l| produces the couple's moment about the axis
        l = np.array([-A_, 0.0, -H_])
        f_star = np.array([0.0, 0.0, -W]) + np.cross(l / np.linalg.norm(l), np.array([0, -tau, 0])) / np.linalg.norm(l)
        theta = math.copysign(math.atan2(np.linalg.norm(np.cross(f_star, l)), np.dot(f_star, l)),
                              A_ - tau / W)
        assert c.force_angle_angle[0, REAR] == pytest.approx(theta, abs=1e-9)
        if tau == W * A_:
            assert abs(c.force_angle[0, REAR]) < 1e-7


def test_force_angle_has_the_sign_of_dsm_and_vanishes_with_it_random_loads() -> None:
    rng = np.random.default_rng(7)
    samples = []
    for _ in range(200):
        R = rot_x(rng.uniform(-0.6, 0.6)) @ rot_y(rng.uniform(-0.6, 0.6))
        samples.append(box(R, a=rng.uniform(0.1, 0.5), b=rng.uniform(0.1, 0.4), h=rng.uniform(0.05, 0.5),
                           accel=rng.normal(0, 4, 3), couple=rng.normal(0, 3, 3)))
    c = criteria(stack(samples))
    assert np.all(np.sign(c.force_angle) == np.sign(c.dynamic_margin))
    assert np.all(np.sign(c.energy_margin) == np.sign(c.static_margin))
    assert np.all(np.abs(c.force_angle_angle) <= math.pi + 1e-12)


def test_dsm_equals_the_ground_normal_forces_moment_in_the_model_on_flat_ground() -> None:
    # W * DSM_e is the moment of the applied load about edge e; where the model's balance holds and
    # all contacts are coplanar it is minus the moment of the ground normal forces about that line
    # (the wheels of the edge contribute nothing): independent route from the normal forces.
    s, out = run(4, 2, "physical", 10.0)
    ok = np.abs(out.balance_residual).max(axis=1) < 1e-9
    assert ok.mean() > 0.9
    c = criteria(out)
    P, n, N = out.contact_points, out.surface_normals, out.normal_force
    for e, (a, b) in enumerate(EDGE_WHEELS):
        axis = P[:, b] - P[:, a]
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        ground = np.einsum("nwk,nk->n", np.cross(P - P[:, a][:, None], N[..., None] * n), axis)
        np.testing.assert_allclose(c.dynamic_margin[ok, e] * out.weight, -ground[ok], atol=1e-9)


# ----------------------------------------------------------------------------- the real model

def _model():
    return RoverModel(params(), "physical")


def test_static_conf0_ssm_equals_dsm_equals_thesis_margin_per_weight() -> None:
    out = _model().evaluate(static_input())
    c = criteria(out)
    # by hand: shoulders 0.4 m at 45 deg put the contacts 0.4 sin 45 ahead/behind; the platform's
    # half width 0.2 m is the half track
    a3 = float(params().a[2])
    np.testing.assert_allclose(c.static_margin[0], [a3 * math.sin(math.pi / 4)] * 2 + [0.2, 0.2], atol=1e-12)
    np.testing.assert_allclose(c.dynamic_margin[0], c.static_margin[0], atol=1e-12)
    np.testing.assert_allclose(out.margin_per_weight[0], c.dynamic_margin[0], atol=1e-12)
    assert np.all(c.energy_margin[0] > 0) and np.all(c.force_angle[0] > 0)
    h = out.centre_of_mass[0, 2] - out.contact_points[0, :, 2].mean()
    np.testing.assert_allclose(c.energy_margin[0], np.hypot(c.static_margin[0], h) - h, atol=1e-12)
    np.testing.assert_allclose(c.force_angle[0], out.weight * np.arctan2(c.static_margin[0], h), atol=1e-9)


def test_static_rover_with_shoulders_asymmetric_fore_aft() -> None:
    # front shoulders 30 deg, rear 45 deg: front contacts higher than the rear (side edges
    # inclined): DSM = SSM cos(psi) on the side edges, the thesis convention's margin (fixed x
    # axis) = SSM there, the physical margin (the moment about the edge line) = DSM everywhere
    out = _model().evaluate(static_input((30, -45, -30, 45)))
    listing = RoverModel(params(), "thesis").evaluate(static_input((30, -45, -30, 45)))
    c = criteria(out)
    p = out.contact_points[0]
    side = p[LR] - p[LF]
    cos_psi = math.hypot(side[0], side[1]) / np.linalg.norm(side)
    assert cos_psi < 0.999
    np.testing.assert_allclose(c.dynamic_margin[0, [LEFT, RIGHT]], c.static_margin[0, [LEFT, RIGHT]] * cos_psi, atol=1e-12)  # noqa: E501
    np.testing.assert_allclose(c.dynamic_margin[0, [FRONT, REAR]], listing.margin_per_weight[0, [FRONT, REAR]],
                               atol=1e-12)
    np.testing.assert_allclose(c.static_margin[0], listing.margin_per_weight[0], atol=1e-12)
    np.testing.assert_allclose(c.dynamic_margin[0], out.margin_per_weight[0], atol=1e-12)


def test_real_rover_rolled_by_the_imu_tips_at_the_hand_computed_angle() -> None:
    level = _model().evaluate(static_input())
    half_track = -level.contact_points[0, RF, 1]  # 0.2 m
    height = level.centre_of_mass[0, 2] - level.contact_points[0, RF, 2]
    tip = math.atan(half_track / height)
    angles = np.array([0.0, tip / 2, tip - 1e-4, tip, tip + 1e-4])
    inp = static_input(n=len(angles))
    inp.attitude[:, 0] = angles  # roll: right side down
    out = _model().evaluate(inp)
    c = criteria(out)
    # the right edge: y' = b cos - h sin, as for the box
    np.testing.assert_allclose(
        c.static_margin[:, RIGHT], half_track * np.cos(angles) - height * np.sin(angles), atol=1e-12
    )
    for name in ("static_margin", "energy_margin", "dynamic_margin", "force_angle"):
        v = getattr(c, name)[:, RIGHT]
        assert abs(v[3]) < 1e-10, name
        assert v[2] > 0 > v[4], name
        assert np.argmin(getattr(c, name)[2]) == RIGHT
    # the thesis margin reaches zero there too
    assert abs(out.margin_per_weight[3, RIGHT]) < 1e-9
    assert out.margin_per_weight[2, RIGHT] > 0


def test_case4_test3_forward_acceleration_tips_backwards_inside_the_polygon() -> None:
    # physical convention, 5 m/s^2: the front wheels lift from t = 123 s while the centre of mass
    # stays well inside the support polygon: SSM and NESM miss it, DSM and FASM (and the thesis
    # margin) are at zero on the rear edge.
    s, out = run(4, 3, "physical", 10.0)
    c = criteria(out, support_from_hint(s.contact_hint))
    lost = (out.normal_force[:, [RF, LF]] <= 0).all(axis=1)
    i = int(np.argmax(lost))
    assert s.t[i] == pytest.approx(123.0, abs=0.15)
    assert c.static_margin_min[i] > 0.25 and c.energy_margin_min[i] > 0.1
    assert np.all(c.static_margin_min > 0.1)
    assert c.dynamic_margin[i, REAR] <= 1e-9 and c.force_angle[i, REAR] <= 1e-7
    assert np.argmin(c.dynamic_margin[i]) == REAR
    assert np.all(c.dynamic_margin_min[:i] > 0)  # before it, stable
    np.testing.assert_allclose(c.dynamic_margin[:i], out.margin_per_weight[:i], atol=1e-9)


def test_three_wheel_support_uses_the_diagonal() -> None:
    # a rectangular box with LR off the ground stands on the triangle RF, RR, LF whose diagonal
    # RR -> LF passes through the middle: moving the centre of mass by (dx, dy) toward RF gives a
    # static margin on that diagonal of (dx b + dy a) / sqrt(a^2 + b^2) ... with the sign of the side
    for dx, dy in ((0.0, 0.0), (0.05, -0.02), (-0.04, 0.01)):
        b = box(np.eye(3))
        b.centre_of_mass = b.centre_of_mass + np.array([[dx, dy, 0.0]])
        b.applied_moment = np.cross(b.centre_of_mass, b.applied_force)
        sup = np.array([[True, True, True, False]])
        c = criteria(b, sup)
        # diagonal from RR (-a, -b) to LF (a, b): direction (a, b); the inside (RF at (a, -b)) is on its right
        d = (dx * B_ - dy * A_) / math.hypot(A_, B_)
        assert c.static_margin[0, REAR] == pytest.approx(d, abs=1e-12)
        assert c.static_margin[0, LEFT] == pytest.approx(d, abs=1e-12)
        assert c.dynamic_margin[0, LEFT] == pytest.approx(d, abs=1e-12)
        assert c.static_margin[0, FRONT] == pytest.approx(A_ - dx, abs=1e-12)
        assert c.static_margin[0, RIGHT] == pytest.approx(B_ + dy, abs=1e-12)


def test_two_wheel_support_is_never_stable_and_fewer_is_nan() -> None:
    b = stack([box(np.eye(3)), box(np.eye(3)), box(rot_y(-0.3))])
    sup = np.array([[False, True, False, True], [True, False, False, False], [False, True, False, True]])
    c = criteria(b, sup)
    # rear pair only, level: the centre of mass is a_half ahead of the segment: -a_half everywhere
    np.testing.assert_allclose(c.static_margin[0], -A_, atol=1e-12)
    np.testing.assert_allclose(c.dynamic_margin[0], -A_, atol=1e-12)
    assert np.all(c.force_angle[0] < 0) and np.all(c.energy_margin[0] < 0)
    assert np.all(np.isnan(c.static_margin[1])) and np.isnan(c.dynamic_margin_min[1])
    assert np.all(c.static_margin[2] <= 0)


def test_criteria_with_the_scenario_hint_shape_and_minima() -> None:
    s, out = run(5, 1, "physical", 1.0)  # physical LR off the ground all along
    c = criteria(out, support_from_hint(s.contact_hint))
    assert isinstance(c, CriteriaOutput) and len(c) == len(s.t)
    for name in ("force_angle", "static_margin", "energy_margin", "dynamic_margin"):
        v = getattr(c, name)
        assert v.shape == (len(s.t), 4) and np.all(np.isfinite(v))
        np.testing.assert_array_equal(getattr(c, name + "_min"), v.min(axis=1))
    np.testing.assert_array_equal(c.static_margin[:, REAR], c.static_margin[:, LEFT])  # the diagonal
    assert np.all(c.edge_wheels[:, REAR] == [RR, LF])


_CRITERIA_FIELDS = (
    "force_angle",
    "force_angle_angle",
    "static_margin",
    "energy_margin",
    "dynamic_margin",
    "force_angle_min",
    "static_margin_min",
    "energy_margin_min",
    "dynamic_margin_min",
    "edge_wheels",
    "support",
)


@pytest.mark.parametrize("case,test", [(1, 1), (4, 3), (5, 1), (9, 1)])
def test_one_sample_path_gives_the_batch_bits(case: int, test: int) -> None:
    # criteria() of one sample (the node's cycle, here a stand-in without surface normals) gives
    # the bits of the whole batch (evaluate's call), for every support set (four, three, two,
    # one wheel) and sign of zero
    s, out = run(case, test, "physical", 2.0)
    n = len(s.t)
    rng = np.random.default_rng(case * 10 + test)
    support = support_from_hint(s.contact_hint)
    support[::3] = rng.random((len(support[::3]), 4)) < 0.7
    batch = criteria(out, support)
    for i in range(n):
        one = criteria(
            Loads(
                out.contact_points[i : i + 1],
                out.centre_of_mass[i : i + 1],
                out.applied_force[i : i + 1],
                out.applied_moment[i : i + 1],
                out.weight,
            ),
            support[i : i + 1],
        )
        for name in _CRITERIA_FIELDS:
            a, b = getattr(batch, name)[i : i + 1], getattr(one, name)
            assert a.shape == b.shape and a.dtype == b.dtype, name
            np.testing.assert_array_equal(a, b, err_msg=f"{name} at sample {i}")
            np.testing.assert_array_equal(np.signbit(a), np.signbit(b), err_msg=f"{name} at sample {i}")


def test_bad_input_is_rejected() -> None:
    b = box(np.eye(3))
    with pytest.raises(ValueError):
        criteria(b, np.ones((2, 4), bool))
    bad = Loads(b.contact_points[:, :3], b.centre_of_mass, b.applied_force, b.applied_moment, b.weight)
    with pytest.raises(ValueError):
        criteria(bad)
    with pytest.raises(ValueError):
        criteria(Loads(b.contact_points, b.centre_of_mass, b.applied_force, b.applied_moment, 0.0))


def test_thresholds_for_comparable_warnings() -> None:
    # a static rover with its centre of mass h above a level edge and d inside it
    d, h, W = 0.05, 0.25, 40.0
    assert force_angle_threshold(d, W, h) == pytest.approx(W * math.atan(d / h))
    assert energy_margin_threshold(d, h) == pytest.approx(math.sqrt(d * d + h * h) - h)
    c = criteria(box(np.eye(3), a=d, b=d, h=h, mass=W / G))
    assert c.force_angle[0, FRONT] == pytest.approx(force_angle_threshold(d, W, h), abs=1e-9)
    assert c.energy_margin[0, FRONT] == pytest.approx(energy_margin_threshold(d, h), abs=1e-12)
    with pytest.raises(ValueError):
        force_angle_threshold(d, W, 0.0)


# ----------------------------------------------------------------------------- time to tip


def test_time_to_tip_linear_ramp_exact() -> None:
    t = np.arange(0.0, 12.0, 0.1)
    m = 1.0 - 0.1 * t  # crosses at t = 10 s
    ttt = TimeToTip(TimeToTipConfig(window=2.0, min_samples=5)).run(t, m)
    assert np.all(np.isinf(ttt[:4]))  # fewer than 5 samples
    ahead = (t >= 0.4) & (t < 10.0 - 1e-9)
    np.testing.assert_allclose(ttt[ahead], 10.0 - t[ahead], atol=1e-9)
    assert np.all(ttt[t >= 10.0 - 1e-9] == 0.0)


def test_time_to_tip_quadratic_exact_with_order_2() -> None:
    t = np.arange(0.0, 10.0, 0.05)
    m = 0.5 + 0.02 * t - 0.01 * t**2  # root at t = 1 + sqrt(51) = 8.1414 s
    root = 1.0 + math.sqrt(51.0)
    ttt = TimeToTip(TimeToTipConfig(window=1.0, min_samples=5, order=2, horizon=100.0)).run(t, m)
    ahead = (t >= 1.0) & (t < root)
    np.testing.assert_allclose(ttt[ahead], root - t[ahead], atol=1e-8)
    # the linear fit of the same margin: the tangent's root, later than the true one while the
    # margin bends down (local slope of the fitted window centre, exact for a parabola)
    lin = TimeToTip(TimeToTipConfig(window=1.0, min_samples=5, order=1, horizon=100.0)).run(t, m)
    i = int(np.searchsorted(t, 6.0))
    assert lin[i] > ttt[i]


def test_time_to_tip_rising_flat_and_already_reached() -> None:
    t = np.arange(0.0, 5.0, 0.1)
    tt = TimeToTip()
    assert np.all(np.isinf(tt.run(t, 0.1 + 0.01 * t)))  # rising
    assert np.all(np.isinf(tt.run(t, np.full_like(t, 0.1))))  # flat
    assert np.all(tt.run(t, -0.01 - 0.01 * t) == 0.0)  # already <= 0
    assert np.all(tt.run(t, np.zeros_like(t)) == 0.0)


def test_time_to_tip_horizon_and_nan_and_restart() -> None:
    cfg = TimeToTipConfig(window=1.0, min_samples=3, horizon=5.0)
    tt = TimeToTip(cfg)
    t = np.arange(0.0, 3.0, 0.1)
    assert np.all(np.isinf(tt.run(t, 1.0 - 0.01 * t)[5:]))  # crossing at 100 s > horizon
    v = tt.run(t, 1.0 - 0.25 * t)  # crossing at 4 s: within
    np.testing.assert_allclose(v[5:], 4.0 - t[5:], atol=1e-9)
    tt.reset()
    for ti in (0.0, 0.1, 0.2, 0.3):
        tt.update(ti, 1.0 - 0.25 * ti)
    assert math.isnan(tt.update(0.4, math.nan))  # UNKNOWN cycle: NaN, not stored
    assert tt.update(0.5, 1.0 - 0.25 * 0.5) == pytest.approx(3.5)
    # time going backwards (replay restarted): a fresh history
    assert math.isinf(tt.update(0.0, 1.0))
    # step and batch agree
    t2 = np.arange(0.0, 4.0, 0.1)
    m2 = 1.0 - 0.2 * t2 + 0.01 * np.sin(7 * t2)
    batch = TimeToTip(cfg).run(t2, m2)
    tt2 = TimeToTip(cfg)
    np.testing.assert_array_equal(batch, [tt2.update(a, b) for a, b in zip(t2, m2)])


def test_time_to_tip_window_drops_old_samples() -> None:
    # a margin falling fast long ago and flat now: only the window's flat part is fitted
    t = np.arange(0.0, 10.0, 0.1)
    m = np.where(t < 5.0, 1.0 - 0.1 * t, 0.5)
    v = TimeToTip(TimeToTipConfig(window=1.0, min_samples=5)).run(t, m)
    assert v[int(np.searchsorted(t, 4.0))] == pytest.approx(6.0, abs=1e-9)
    assert np.all(np.isinf(v[t >= 6.05]))


@pytest.mark.parametrize(
    "kw",
    [
        dict(window=0.0),
        dict(window=-1.0),
        dict(horizon=math.inf),
        dict(order=3),
        dict(order=0),
        dict(min_samples=1),
        dict(min_samples=2, order=2),
        dict(min_samples=2.5),
        dict(warn_time=0.0),
        dict(window=True),
    ],
)
def test_time_to_tip_parameters_validated(kw: dict) -> None:
    with pytest.raises(ValueError):
        TimeToTip(TimeToTipConfig(**kw))


def test_warn_early_rule() -> None:
    ttt = np.array([0.0, 1.0, 2.999, 3.0, math.inf, math.nan])
    assert warn_early(ttt, 3.0).tolist() == [True, True, True, False, False, False]
    assert TimeToTip(TimeToTipConfig(warn_time=1.5)).warn(ttt).tolist() == [True, True, False, False, False, False]
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            warn_early(ttt, bad)


def test_time_to_tip_on_a_scenario_predicts_the_loss() -> None:
    # case 4 test 3 (physical, 10 Hz): the thesis margin falls steadily to 0 at 123 s; the linear
    # predictor's estimate a few seconds before is within 15 % of the remaining time
    s, out = run(4, 3, "physical", 10.0)
    ttt = TimeToTip().run(s.t, out.margin_min_per_weight)
    i_loss = int(np.argmax(out.margin_min_per_weight <= 1e-9))
    for before in (2.0, 5.0):
        j = i_loss - int(before * 10)
        assert ttt[j] == pytest.approx(s.t[i_loss] - s.t[j], rel=0.15)
    assert ttt[i_loss] == 0.0
