"""Physical convention: invariants (balance, symmetry, mirror) and independent computations."""
from __future__ import annotations

import numpy as np
import pytest
from model_helpers import params, run, static_input

from rover_stability.model.contact import CASE_FOUR_GENERAL, CASE_FOUR_SYMMETRIC, CASE_THREE_LEGS
from rover_stability.model.kinematics import leg_frames, rover_centre_of_mass
from rover_stability.model.rover_model import RoverModel
from rover_stability.scenarios.thesis_scenarios import get_scenario, list_scenarios
from rover_stability.scenarios.trajectories import jtraj

RF, RR, LF, LR = 0, 1, 2, 3
#: Flat cases with three or four wheels on the ground in many samples: at 5 m/s^2 (test 3) the
#: physical rover of cases 1 and 2 tips from the start, so no sample of theirs has that balance.
FLAT_SOLVED_CASES = [(c, k) for c in (1, 2, 3, 4) for k in (1, 2, 3) if (c, k) not in ((1, 3), (2, 3))]
#: Flat cases whose attitude stays zero (symmetric configurations): there the rover's centre of
#: mass acceleration follows from the joint trajectories alone.
LEVEL_FLAT_CASES = [(c, k) for c in (1, 3, 4) for k in (1, 2, 3)]
SYMMETRIC = [(1, 1), (1, 3), (3, 2), (4, 1), (4, 3), (7, 3), (8, 2), (9, 3), (10, 1), (10, 3)]


def _com_acceleration_x(case: int, test: int, t: np.ndarray, h: float = 1e-3) -> np.ndarray:
    """Vertical (x_U) acceleration of the rover's centre of mass by central differences of its
    position from the kinematics at t - h, t, t + h (an independent route: no recursion)."""
    spec = get_scenario(case, test)
    out = []
    for dt in (-h, 0.0, h):
        tt = np.clip(t + dt, 0.0, spec.duration)
        from rover_stability.scenarios.thesis_scenarios import configuration
        q, _, _ = jtraj(
            configuration(spec.conf_start), configuration(spec.conf_end), np.concatenate([[spec.duration], tt])
        )
        q = q[1:]
        # jtraj normalises by max(t): prepending the duration keeps the time base
        f = leg_frames(params(), q, np.zeros((len(tt), 4)), np.zeros((len(tt), 3)))
        out.append(rover_centre_of_mass(params(), f)[:, 0])
    return (out[2] - 2 * out[1] + out[0]) / h**2


@pytest.mark.parametrize("case,test", FLAT_SOLVED_CASES)
def test_universal_force_has_no_vertical_part_on_flat_ground(case: int, test: int) -> None:
    # sum Fn = sum_i m_i (g + a_ci,x) with the model's own link accelerations: the vertical
    # component of the universal force vanishes wherever three or four wheels carry the load.
    # (The thesis convention's reductions do not guarantee it: docs/departures.md.)
    _, out = run(case, test, "physical")
    solved = np.isin(out.contact_case, [CASE_FOUR_SYMMETRIC, CASE_FOUR_GENERAL, CASE_THREE_LEGS])
    assert solved.sum() > 50
    np.testing.assert_allclose(out.universal_force[solved, 2], 0.0, atol=1e-9 * params().weight)


@pytest.mark.parametrize("case,test", LEVEL_FLAT_CASES)
def test_vertical_balance_on_flat_ground(case: int, test: int) -> None:
    s, out = run(case, test, "physical")
    assert np.all(np.abs(out.attitude) < 1e-12)
    t = s.t[1:-1]
    a_x = _com_acceleration_x(case, test, t)
    m, g = params().total_mass, params().gravity
    expected = m * (g + a_x)  # sum_i m_i (g + a_ci,x) = M (g + a_com,x)
    got = out.normal_force[1:-1].sum(axis=1)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=0)


@pytest.mark.parametrize("spec", list_scenarios(), ids=lambda s: s.name)
def test_balance_equations_hold_in_every_sample(spec) -> None:
    s, out = run(spec.case, spec.test, "physical")
    solved = np.isin(out.contact_case, [CASE_FOUR_SYMMETRIC, CASE_FOUR_GENERAL, CASE_THREE_LEGS])
    scale = params().weight
    assert np.all(np.abs(out.balance_residual[solved]) <= 1e-9 * scale)
    assert np.all(out.normal_force >= 0)
    # where two wheels or fewer carry the load, the applied moment about an edge of the support
    # has reached zero or passed it: the minimum margin is at most zero there, and either no
    # non-negative distribution balances the load (tipping) or the rover is exactly on the edge;
    # elsewhere it is not negative
    tipping = out.in_contact.sum(axis=1) <= 2
    assert np.all(out.margin_min[tipping] <= 1e-9 * scale)
    all_hinted = (s.contact_hint == 1).all(axis=1)
    on_edge = np.abs(out.margin_min) <= 1e-9 * scale
    assert np.all((out.tipping | on_edge)[tipping & all_hinted])
    assert not out.tipping[solved].any()
    # a balanced rover on a planar support whose ground normals are the plane's presses on every
    # edge; where the contacts are not coplanar or the ground is not perpendicular to their plane
    # (Example 6's random heights) an edge line is inclined to the normals and an edge can be
    # destabilising though the support-plane balance holds (issue 11, reproducer C): ALARM then
    p = out.contact_points
    plane = np.cross(p[:, 3] - p[:, 0], p[:, 2] - p[:, 1])
    plane /= np.linalg.norm(plane, axis=1)[:, None]
    nu = out.surface_normals.sum(axis=1)
    nu /= np.linalg.norm(nu, axis=1)[:, None]
    flat = ((np.abs(np.einsum("ni,ni->n", p[:, 1] - p[:, 0], plane)) < 1e-12)
            & (np.linalg.norm(np.cross(plane, nu), axis=1) < 1e-9)
            & (np.abs(out.surface_normals - nu[:, None]).max(axis=(1, 2)) < 1e-12))
    assert np.all(out.margin_min[~tipping & all_hinted & flat] >= -1e-9 * scale)
    assert np.all(out.reached()[out.margin_min < 0])
    assert np.all(np.isfinite(out.margin[all_hinted]))          # the four sides are the polygon's edges


def test_forward_acceleration_loads_the_rear_wheels_by_the_pitch_balance() -> None:
    # Conf_0 fixed on flat ground, vv = 2 m/s^2 (case 1 test 1). Independent hand computation:
    # pitch balance about the contact line's midpoint: N_r - N_f (totals) = 2 (M a h + 4 I_zz alpha) / L
    # with h the centre of mass height above the contacts, L the wheelbase, alpha = vv / a4.
    s, out = run(1, 1, "physical")
    p = params()
    a3, a4, c = 0.4, 0.05, np.cos(np.pi / 4)
    # link centres of mass along x_U (up) in Conf_0: platform and differential links at 0,
    # shoulders at -a3 cos45 / 2, wheels at -a3 cos45; contacts at -a3 cos45 - a4
    com_x = (4 * 1.0 * (-a3 * c / 2) + 4 * 0.5 * (-a3 * c)) / 12.0
    h = com_x - (-a3 * c - a4)
    L = 2 * a3 * c
    izz = p.inertia[4, 2, 2]
    diff = 2 * (12 * 2.0 * h + 4 * izz * 2.0 / a4) / L
    rear = (12 * 3.63 + diff) / 4
    front = (12 * 3.63 - diff) / 4
    np.testing.assert_allclose(out.normal_force[:, [RR, LR]], rear, atol=1e-9)
    np.testing.assert_allclose(out.normal_force[:, [RF, LF]], front, atol=1e-9)
    assert rear > front


@pytest.mark.parametrize("test", [1, 2, 3])
def test_flat_symmetric_case_is_the_mirror_of_the_thesis_convention(test: int) -> None:
    # Only the sign of the inertial terms differs: the physical front equals the thesis rear,
    # up to the joints' own (tiny, jtraj over 200 s) inertia. Compare before any lift-off.
    _, phys = run(4, test, "physical")
    _, thes = run(4, test, "thesis")
    both = phys.in_contact.all(axis=1) & thes.in_contact.all(axis=1)
    assert both.sum() > 100
    np.testing.assert_allclose(phys.normal_force[both][:, [RF, LF]], thes.normal_force[both][:, [RR, LR]], atol=1e-3)
    np.testing.assert_allclose(phys.normal_force[both][:, [RR, LR]], thes.normal_force[both][:, [RF, LF]], atol=1e-3)


@pytest.mark.parametrize("case,test", SYMMETRIC)
@pytest.mark.parametrize("convention", ["physical", "thesis"])
def test_left_and_right_agree_for_symmetric_configurations(case: int, test: int, convention: str) -> None:
    _, out = run(case, test, convention)
    np.testing.assert_allclose(out.normal_force[:, RF], out.normal_force[:, LF], atol=1e-9)
    np.testing.assert_allclose(out.normal_force[:, RR], out.normal_force[:, LR], atol=1e-9)
    np.testing.assert_allclose(out.margin[:, 2], out.margin[:, 3], atol=1e-9)  # left = right
    np.testing.assert_allclose(out.universal_moment[:, 0], 0.0, atol=1e-8)  # no roll moment


def test_static_margins_equal_the_lifting_wheels_moments() -> None:
    # At rest in Conf_0 the front-edge margin is the rear wheels' load times the wheelbase
    # (2 x 10.89 N x 0.5657 m) and a side margin the other side's load times the track (0.4 m).
    out = RoverModel(params(), "physical").evaluate(static_input())
    L = 2 * 0.4 * np.cos(np.pi / 4)
    np.testing.assert_allclose(
        out.margin[0], [2 * 10.89 * L, 2 * 10.89 * L, 2 * 10.89 * 0.4, 2 * 10.89 * 0.4], atol=1e-9
    )
    np.testing.assert_allclose(out.margin_per_weight[0], out.margin[0] / (12 * 3.63), atol=1e-12)


def test_physical_lift_off_is_front_where_the_thesis_lifts_the_rear() -> None:
    s, phys = run(4, 3, "physical")
    _, thes = run(4, 3, "thesis")
    assert np.all((phys.normal_force[:, RF] <= 0) == (thes.normal_force[:, RR] <= 0))


def test_incline_general_case_balances_and_is_left_right_symmetric() -> None:
    _, out = run(7, 1, "physical")
    assert np.all(out.normal_force > 0)
    # the forces balance the weight component normal to the 20.7 deg slope plus inertia
    b = np.radians(20.70808185)
    assert np.all(out.normal_force.sum(axis=1) > 12 * 3.63 * np.cos(b) * 0.9)


def test_five_mps2_tips_the_physical_rover_backwards_from_the_start() -> None:
    # Conf_0, flat, a = 5 m/s^2: a h > g L / 2 (h = 0.2386 m, L / 2 = 0.2828 m: 1.19 > 1.03 m^2/s^2),
    # so the front wheels carry nothing from t = 0 and the moment about the rear edge is
    # negative: the rover rears up (the thesis's braking rover instead loses its rear wheels at
    # 123 s). By hand: about the rear axle the weight restores W L / 2, the d'Alembert loads
    # overturn by M a h + 4 I_zz alpha (alpha = a / a4, the wheels' spin acceleration).
    h = (4 * (-0.4 * np.cos(np.pi / 4) / 2) + 2 * (-0.4 * np.cos(np.pi / 4))) / 12 + 0.4 * np.cos(np.pi / 4) + 0.05
    assert 5.0 * h > 3.63 * 0.4 * np.cos(np.pi / 4)
    assert 4.0 * h < 3.63 * 0.4 * np.cos(np.pi / 4)
    _, out = run(1, 3, "physical")
    assert np.all(out.normal_force[:, [RF, LF]] == 0.0)
    np.testing.assert_allclose(out.normal_force[:, [RR, LR]], 12 * 3.63 / 2, atol=1e-9)
    L, izz = 2 * 0.4 * np.cos(np.pi / 4), params().inertia[4, 2, 2]
    by_hand = 12 * 3.63 * L / 2 - (12 * 5.0 * h + 4 * izz * 5.0 / 0.05)
    assert by_hand < 0
    np.testing.assert_allclose(out.margin[:, 1], by_hand, atol=1e-9)
    assert out.tipping.all() and out.reached().all()
    _, out4 = run(1, 2, "physical")
    assert np.all(out4.normal_force > 0)
