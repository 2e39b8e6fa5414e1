"""Issue 12: the kinematic attitude as the rover's rest pose, wheel contact from geometry, joint
limits.

"On the ground" is checked by an independent forward kinematics: Pinocchio's model of the rover
(model/reference/pinocchio_model.py, its own joint placements and kinematics), never the rest-pose
solver's residual. With the contact points c_w (thesis axes, x up) and the ground heights h_w, the
wheels that touch are those where c_w,x - h_w is minimal (the platform height is whatever puts that
minimum on the ground): a rover resting with three or four wheels on the ground and none below has
three or four wheels at that minimum, to 1e-9 m; a wheel below would be the minimum alone.
"""
from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from model_helpers import params, scenario

from rover_stability.model import frames as fr
from rover_stability.model.attitude import AttitudeError, kinematic_attitude, listing_attitude_soa
from rover_stability.model.kinematics import leg_frames
from rover_stability.model.margins import UNKNOWN
from rover_stability.model.reference import pinocchio_model as pm
from rover_stability.model.rest_pose import rest_pose_soa, wheel_clearance
from rover_stability.model.rover_model import MAX_JOINT_ANGLE, InputError, ModelInput, RoverModel
from rover_stability.model.rover_parameters import load_params
from rover_stability.pipeline.config import PipelineConfig
from rover_stability.pipeline.stability_pipeline import StabilityPipeline
from rover_stability.pipeline.stamps import ns_from_seconds as ns
from rover_stability.scenarios.thesis_scenarios import list_scenarios

DATA = Path(__file__).parents[1] / "data" / "geometry_reproducers.json"
REPRODUCERS = {c["name"]: c for c in json.loads(DATA.read_text())["cases"]}
TOUCH = 1e-9          # m


@pytest.fixture(scope="module")
def rpm() -> Any:
    return pm.build_model(params())


def model_input(case: dict[str, Any]) -> ModelInput:
    """A reproducer as a one-sample ModelInput (attitude None: kinematic)."""
    def a(key: str, dtype: Any = float) -> np.ndarray | None:
        return None if case.get(key) is None else np.array([case[key]], dtype=dtype)
    return ModelInput(
        joint_position=a("joint_position"), joint_velocity=a("joint_velocity"),
        joint_acceleration=a("joint_acceleration"), ground_height=a("ground_height"),
        slope_longitudinal=a("slope_longitudinal"), slope_lateral=a("slope_lateral"),
        contact_hint=a("contact_hint", np.uint8), attitude=a("attitude"),
        angular_velocity=a("angular_velocity"), angular_acceleration=a("angular_acceleration"),
        linear_acceleration=a("linear_acceleration"))


def pinocchio_heights(rpm: Any, attitude_rep: np.ndarray, joint_position: np.ndarray,
                      slope_longitudinal: np.ndarray, ground_height: np.ndarray) -> np.ndarray:
    """c_w,x - h_w (4,) physical order, contact points from Pinocchio's kinematics at the REP 103
    attitude [roll, pitch, yaw] with the heading removed (yaw 0: the frame the model computes in)."""
    pin = pm.import_pinocchio()
    att = fr.attitude_from_rep(np.asarray(attitude_rep, float))
    att[0] = 0.0
    q = fr.joints_to_thesis_legs(np.asarray(joint_position, float))
    z3 = np.zeros(3)
    st = pm.pin_state(rpm, rpm.model.createData(), att, z3, z3, z3, q, np.zeros((4, 4)), np.zeros((4, 4)),
                      fr.wheels_from_physical(np.asarray(slope_longitudinal, float)), np.zeros((4, 3)))
    del pin
    return fr.wheels_to_physical(st.contact[:, 0] - fr.wheels_from_physical(np.asarray(ground_height, float)))


def touching(heights: np.ndarray) -> np.ndarray:
    """(4,) bool: the wheels at the minimum of c_x - h (to TOUCH)."""
    return heights - heights.min() <= TOUCH


# --- E1-E3: the reproducers --------------------------------------------------------------

def test_e1_opposite_differentials_pitch_the_platform_with_four_wheels_down(rpm: Any) -> None:
    inp = model_input(REPRODUCERS["E1"])
    out = RoverModel(params()).evaluate(inp)
    # differential_l = +0.1, differential_r = -0.1 rad: the rest pose pitches -0.1 rad, four level
    np.testing.assert_allclose(out.attitude[0, :2], [0.0, -0.1], atol=1e-12)
    hts = pinocchio_heights(rpm, out.attitude[0], inp.joint_position[0], inp.slope_longitudinal[0],
                            inp.ground_height[0])
    assert touching(hts).all(), hts
    # the listing's eq. 2.34 (the theta1 term's sign) gave +0.1 and its LF, LR contacts 0.112 m apart
    listing = listing_attitude_soa(params(), fr.joints_to_thesis_legs(inp.joint_position).transpose(1, 2, 0),
                                   np.zeros((4, 1)), np.zeros((4, 1)), np.zeros((4, 1), np.uint8))
    bad = pinocchio_heights(rpm, fr.attitude_to_rep(listing.T)[0], inp.joint_position[0],
                            inp.slope_longitudinal[0], inp.ground_height[0])
    assert abs(bad[2] - bad[3]) == pytest.approx(0.112, abs=1e-3)


@pytest.mark.parametrize("name,lifted", [("E2", "LR"), ("E3", "LR")])
def test_e2_e3_three_wheels_on_the_ground_and_the_fourth_above(rpm: Any, name: str, lifted: str) -> None:
    """E2 (shoulder_lf -30 deg on flat ground) and E3 (Conf_0, the ground under LF 0.1 m higher):
    three wheels on their ground, the fourth above it, by Pinocchio's kinematics (the listing took
    all four as touching: E2's LR is 6.3 cm above its ground; E3 below)."""
    inp = model_input(REPRODUCERS[name])
    out = RoverModel(params()).evaluate(inp)
    hts = pinocchio_heights(rpm, out.attitude[0], inp.joint_position[0], inp.slope_longitudinal[0],
                            inp.ground_height[0])
    on = touching(hts)
    assert on.sum() == 3 and not on[fr.WHEELS.index(lifted.lower())], hts
    assert hts[fr.WHEELS.index(lifted.lower())] - hts.min() > 0.01
    # and the rest pose's own clearance agrees with the independent one
    clearance = wheel_clearance(params(), inp.joint_position, inp.ground_height, inp.slope_longitudinal)[0]
    np.testing.assert_allclose(clearance, hts - hts.min(), atol=1e-12)


def test_e3_terrain_step_was_misfit_by_the_separate_pitch_and_roll(rpm: Any) -> None:
    inp = model_input(REPRODUCERS["E3"])
    q = fr.joints_to_thesis_legs(inp.joint_position).transpose(1, 2, 0)
    h = fr.wheels_from_physical(inp.ground_height).T
    listing = listing_attitude_soa(params(), q, h, np.zeros((4, 1)), np.zeros((4, 1), np.uint8))
    hts = pinocchio_heights(rpm, fr.attitude_to_rep(listing.T)[0], inp.joint_position[0],
                            inp.slope_longitudinal[0], inp.ground_height[0])
    # the listing's pose (pitch from the left side alone, -0.178 rad) rests on RR alone, the other
    # three 9.7-10 cm above their ground
    assert touching(hts).sum() == 1 and np.sort(hts - hts.min())[1] > 0.09


# --- H: the contact hints choose between the two equilibria of a rocking rover -------------------

def pinocchio_pose(rpm: Any, joint_position: np.ndarray, ground_height: np.ndarray,
                   slope_longitudinal: np.ndarray, triple: tuple[int, ...],
                   start: tuple[float, float] = (0.0, 0.0)) -> dict[str, Any] | None:
    """An independent rest pose on three wheels (physical indices `triple`): Newton's method with
    a central-difference Jacobian on Pinocchio's contact points, roll and pitch (thesis phi, theta;
    no heading) such that the three wheels' c_x - h are equal. Returns the REP attitude, the
    heights c_x - h less their minimum (4,) physical order, whether the fourth wheel is at or
    above its ground and by how much the centre of mass's vertical projection (pin.centerOfMass)
    lies inside the triangle of the three contacts (m, negative outside); None when Newton does
    not converge."""
    pin = pm.import_pinocchio()
    data = rpm.model.createData()
    q_legs = fr.joints_to_thesis_legs(np.asarray(joint_position, float))
    bz = fr.wheels_from_physical(np.asarray(slope_longitudinal, float))
    h = fr.wheels_from_physical(np.asarray(ground_height, float))
    tri = fr.PHYSICAL_TO_THESIS[list(triple)]
    z3, z44 = np.zeros(3), np.zeros((4, 4))

    def state(x: np.ndarray) -> Any:
        return pm.pin_state(rpm, data, np.array([0.0, x[0], x[1]]), z3, z3, z3, q_legs, z44, z44, bz,
                            np.zeros((4, 3)))

    def residual(x: np.ndarray) -> np.ndarray:
        c = state(x).contact[:, 0] - h
        return c[tri[1:]] - c[tri[0]]

    x = np.array(start, float)
    for _ in range(30):
        r = residual(x)
        if np.abs(r).max() < 1e-13:
            break
        eps = 1e-7
        J = np.column_stack([(residual(x + e) - r) / eps for e in np.eye(2) * eps])
        x = x - np.linalg.solve(J, r)
    else:
        return None
    st = state(x)
    hts = st.contact[:, 0] - h
    com = pin.centerOfMass(rpm.model, data, st.q)
    ty, tz = st.contact[tri, 1], st.contact[tri, 2]
    inside = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        ey, ez = ty[b] - ty[a], tz[b] - tz[a]
        inside.append((ey * (com[2] - tz[a]) - ez * (com[1] - ty[a])) / math.hypot(ey, ez))
    # the triangle's orientation: the sign of the third vertex's distance from the first edge
    orient = math.copysign(1.0, (ty[1] - ty[0]) * (tz[2] - tz[0]) - (tz[1] - tz[0]) * (ty[2] - ty[0]))
    fourth = ({0, 1, 2, 3} - set(int(w) for w in tri)).pop()
    rel = hts - hts[tri].mean()
    return {"attitude": fr.attitude_to_rep(np.array([0.0, x[0], x[1]])), "heights": fr.wheels_to_physical(rel),
            "fourth_clearance": float(rel[fourth]), "com_inside": min(orient * v for v in inside),
            "com_height": float(com[0] - (st.contact[tri[0], 0] - h[tri[0]]))}


#: The wheel diagonally opposite each wheel (physical order RF, RR, LF, LR): RF-LR, RR-LF.
DIAGONAL_PARTNER = (3, 2, 1, 0)
H_LIFTED_LF = (fr.WHEELS.index("rf"), fr.WHEELS.index("rr"), fr.WHEELS.index("lr"))
H_LIFTED_RR = (fr.WHEELS.index("rf"), fr.WHEELS.index("lf"), fr.WHEELS.index("lr"))


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_h_the_hinted_off_wheel_is_the_lifted_one(rpm: Any, backend: str) -> None:
    """H: Conf_0, ground RF +0.05 m, LR +0.04 m, LF hinted NO_CONTACT. The rover can rock about the
    RF-LR diagonal: Pinocchio's kinematics give two equilibria, on RF, RR, LR (LF about 9 cm up,
    roll +5.74 deg, pitch -5.10 deg) and on RF, LF, LR (RR up, roll -7.18 deg, pitch +4.09 deg,
    the lower centre of mass). The model rests on the first (the hinted wheel lifted: three
    supports, a positive margin) and, without the hint, on the lower one, as before."""
    h = REPRODUCERS["H"]
    inp = model_input(h)
    lf, rr = fr.WHEELS.index("lf"), fr.WHEELS.index("rr")
    on_rr = pinocchio_pose(rpm, inp.joint_position[0], inp.ground_height[0], inp.slope_longitudinal[0], H_LIFTED_LF)
    on_lf = pinocchio_pose(rpm, inp.joint_position[0], inp.ground_height[0], inp.slope_longitudinal[0], H_LIFTED_RR)
    assert on_rr is not None and on_lf is not None
    for pose, lifted in ((on_rr, lf), (on_lf, rr)):        # both are equilibria with the fourth wheel up
        assert pose["heights"][lifted] == pose["fourth_clearance"] > 0.05 and pose["com_inside"] > 1e-3, pose
    assert on_rr["com_inside"] == pytest.approx(0.029, abs=1e-3)   # the issue: 2.9 cm inside
    assert on_lf["com_height"] < on_rr["com_height"]                 # the old rule's choice: lower by 0.4 mm
    np.testing.assert_allclose(np.degrees(on_rr["attitude"][:2]), [5.74, -5.10], atol=5e-3)
    np.testing.assert_allclose(np.degrees(on_lf["attitude"][:2]), [-7.18, 4.09], atol=5e-3)
    model = RoverModel(load_params(gravity=h["gravity"]), backend=backend)
    out = model.step(inp)
    np.testing.assert_allclose(out.attitude[0, :2], on_rr["attitude"][:2], atol=1e-9)
    hts = pinocchio_heights(rpm, out.attitude[0], inp.joint_position[0], inp.slope_longitudinal[0],
                            inp.ground_height[0])
    assert touching(hts).tolist() == [True, True, False, True] and hts[lf] - hts.min() > 0.08, hts
    assert out.support_count[0] == 3 and out.margin_min[0] > 0 and not out.tipping[0]
    assert out.edge_count[0] == 3                                      # a triangle, not the knife-edge RF-LR
    # no hint: the lower centre of mass, on the wheel the hint would have lifted
    free = model.step(replace(inp, contact_hint=np.zeros((1, 4), np.uint8)))
    np.testing.assert_allclose(free.attitude[0, :2], on_lf["attitude"][:2], atol=1e-9)
    # the clearance function takes the hints the same way
    clearance = wheel_clearance(model.params, inp.joint_position, inp.ground_height, inp.slope_longitudinal,
                                contact_hint=inp.contact_hint)[0]
    np.testing.assert_allclose(clearance, hts - hts.min(), atol=1e-12)


def test_random_kinematic_states_rest_on_no_hinted_off_wheel_another_equilibrium_lifts(rpm: Any) -> None:
    """The suite's seeded random states (test_support_margins.random_input: joints within the
    limits, random hints, rough terrain), kinematic attitude: where the chosen pose rests on a
    wheel hinted NO_CONTACT, no equilibrium that lifts that wheel rests on fewer hinted-off wheels
    (Pinocchio's kinematics and centre of mass, `pinocchio_pose`, each triple solved anew). And
    where the chosen pose lifts a hinted-off wheel, the equilibria resting on it are counted: the
    draws hit the rocking case that H reproduces."""
    from test_support_margins import random_input

    base = random_input(20261219, 200)
    inp = replace(base, attitude=None, angular_velocity=None, angular_acceleration=None)
    model = RoverModel(params())
    good = []
    for i in range(len(inp)):                         # the draws the model accepts (geometry checks)
        try:
            out_i = model.step(inp.sample(i))
        except ValueError:
            continue
        good.append((i, out_i))
    assert len(good) > 170, len(good)
    resting_on_hinted, rocking, overruled = 0, 0, 0
    for i, out in good:
        one = inp.sample(i)
        off = one.contact_hint[0] == 2
        if not off.any():
            continue
        hts = pinocchio_heights(rpm, out.attitude[0], one.joint_position[0], one.slope_longitudinal[0],
                                one.ground_height[0])
        on = touching(hts)
        rested = int((on & off).sum())
        for w in np.flatnonzero(off):
            triple = tuple(int(k) for k in range(4) if k != w)
            if on[w]:
                resting_on_hinted += 1
                # the independent pose that lifts w: not an equilibrium on fewer hinted-off wheels
                alt = pinocchio_pose(rpm, one.joint_position[0], one.ground_height[0], one.slope_longitudinal[0],
                                     triple, start=(0.0, 0.0))
                if alt is None or alt["fourth_clearance"] < 1e-6 or alt["com_inside"] < 1e-6:
                    continue
                alt_on = alt["heights"] <= TOUCH
                assert int((alt_on & off).sum()) >= rested, (i, w, alt, hts)
            elif on.sum() == 3:
                # the chosen pose lifts w: the rover rocks when the pose on the other diagonal's
                # wheels and w (lifting w's diagonal partner) is an equilibrium too (H)
                partner = DIAGONAL_PARTNER[w]
                alt = pinocchio_pose(rpm, one.joint_position[0], one.ground_height[0], one.slope_longitudinal[0],
                                     tuple(j for j in range(4) if j != partner))
                if alt is not None and alt["fourth_clearance"] > 1e-6 and alt["com_inside"] > 1e-6:
                    rocking += 1
                    chosen = pinocchio_pose(rpm, one.joint_position[0], one.ground_height[0],
                                            one.slope_longitudinal[0], tuple(int(j) for j in np.flatnonzero(on)),
                                            start=tuple(fr.attitude_from_rep(out.attitude[0])[1:]))
                    assert chosen is not None
                    overruled += alt["com_height"] < chosen["com_height"]   # H: the old rule's choice
    assert overruled >= 1 and resting_on_hinted >= 1, (rocking, overruled, resting_on_hinted)


# --- property: every joint set within the limits rests on random terrain --------------------------

def random_joints_within_limits(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 12) joints uniform within config/rover.yaml's limits (wheels: any spin)."""
    lim = params().joint_limits
    q = np.empty((n, 12))
    for j in range(12):
        lo, hi = lim[j]
        q[:, j] = rng.uniform(lo, hi, n) if math.isfinite(lo) else rng.uniform(-50.0, 50.0, n)
    return q


def test_random_joints_within_limits_rest_on_random_terrain(rpm: Any) -> None:
    rng = np.random.default_rng(1212)
    n = 300
    q = random_joints_within_limits(rng, n)
    h = rng.uniform(-0.1, 0.1, (n, 4))
    bz = rng.uniform(-math.radians(15), math.radians(15), (n, 4))
    by = rng.uniform(-math.radians(15), math.radians(15), (n, 4))
    z = np.zeros((n, 12))
    inp = ModelInput(joint_position=q, joint_velocity=z, joint_acceleration=z, ground_height=h,
                     slope_longitudinal=bz, slope_lateral=by, contact_hint=np.zeros((n, 4), np.uint8))
    out = RoverModel(params()).evaluate(inp)               # the model accepts every one of them
    counts = []
    for i in range(n):
        hts = pinocchio_heights(rpm, out.attitude[i], q[i], bz[i], h[i])
        counts.append(int(touching(hts).sum()))
    assert min(counts) >= 3, counts


def test_joint_limit_corners_keep_the_wheels_below_the_hips_and_ordered() -> None:
    """Every corner of the limits' box (the 8 limited joints each at a limit), level, on flat
    ground: the wheel centres below the hips (the platform's centre plane), front contacts ahead
    of rear ones, left contacts left of right ones (the model's geometry check passes)."""
    lim = params().joint_limits
    limited = [j for j in range(12) if math.isfinite(lim[j, 0])]
    k = 2 ** len(limited)
    q = np.zeros((k, 12))
    for bit, j in enumerate(limited):
        q[:, j] = lim[j, (np.arange(k) >> bit) & 1]
    f = leg_frames(params(), fr.joints_to_thesis_legs(q), np.zeros((k, 4)), np.zeros((k, 3)))
    assert f.wheel_centre[..., 0].max() == pytest.approx(-0.0074, abs=1e-4)   # the worst corner, rover.yaml
    c = fr.vec_to_rep(f.contact)[:, fr.THESIS_TO_PHYSICAL]           # (k, 4, 3) REP, RF RR LF LR
    assert (c[:, 0, 0] > c[:, 1, 0]).all() and (c[:, 2, 0] > c[:, 3, 0]).all()
    assert (np.minimum(c[:, 2, 1], c[:, 3, 1]) > np.maximum(c[:, 0, 1], c[:, 1, 1])).all()
    z = np.zeros((k, 12))
    z4 = np.zeros((k, 4))
    RoverModel(params()).evaluate(ModelInput(joint_position=q, joint_velocity=z, joint_acceleration=z,
                                             ground_height=z4, slope_longitudinal=z4, slope_lateral=z4,
                                             contact_hint=np.zeros((k, 4), np.uint8)))


def test_four_consistent_contacts_give_one_pose_from_every_triple() -> None:
    """On a plane (heights from the contacts of a tilted rover) all four candidate triples qualify
    with the same pose: the plane's tilt, four wheels at zero clearance."""
    rng = np.random.default_rng(5)
    n = 50
    q = random_joints_within_limits(rng, n)
    att = np.zeros((n, 3))
    att[:, 1:] = rng.uniform(-0.2, 0.2, (n, 2))
    q_legs = fr.joints_to_thesis_legs(q)
    f = leg_frames(params(), q_legs, np.zeros((n, 4)), att)
    h = f.contact[:, :, 0] + 1.0
    roll, pitch, _, clearance = rest_pose_soa(params(), q_legs.transpose(1, 2, 0), h.T, np.zeros((4, n)))
    np.testing.assert_allclose(np.stack([roll, pitch], axis=1), att[:, 1:], atol=1e-12)
    assert np.abs(clearance).max() < 1e-12


# --- the thesis scenarios ------------------------------------------------------------------------

def test_thesis_scenarios_rest_pose_equals_the_listing_wherever_the_listing_rests() -> None:
    """Every sample of the 30 scenarios: where the listing's attitude (eqs 2.34-2.60) puts the four
    wheels on their ground (every sample of cases 1-7 and most of 8-10), the rest pose equals it to
    1e-12; where it does not (the ground's slope changing under a wheel in cases 8-10: the listing
    ignores that the contact moves on the wheel, up to 6.7 mm off), the rest pose has the four
    wheels on their ground."""
    p = params()
    differ = 0
    for spec in list_scenarios():
        inp = scenario(spec.case, spec.test).model_input("kinematic")
        q = fr.joints_to_thesis_legs(inp.joint_position)
        h = fr.wheels_from_physical(inp.ground_height)
        bz = fr.wheels_from_physical(inp.slope_longitudinal)
        hint = fr.wheels_from_physical(inp.contact_hint)
        listing = listing_attitude_soa(p, q.transpose(1, 2, 0), h.T, bz.T, hint.T).T
        rest = kinematic_attitude(p, q, h, bz, hint)
        for att in (listing, rest):
            c = leg_frames(p, q, bz, att).contact[:, :, 0] - h
            misfit = c.max(axis=1) - c.min(axis=1)
            if att is listing:
                rests = misfit < 1e-12
            else:
                assert misfit.max() < 1e-9, spec.name
        np.testing.assert_allclose(rest[rests], listing[rests], atol=1e-12, rtol=0, err_msg=spec.name)
        if spec.case <= 7:
            assert rests.all(), spec.name
        differ += int((~rests).sum())
    assert differ > 0


# --- wheel contact from geometry with the IMU attitude ----------------------------------------

def _pipeline_cycle(position: np.ndarray, attitude_source: str = "imu", **terrain: Any) -> Any:
    p = StabilityPipeline(params(), PipelineConfig(attitude_source=attitude_source, joint_accel_time_constant=0.0))
    ground = {"ground_height": [0.0] * 4, "slope_longitudinal": [0.0] * 4, "slope_lateral": [0.0] * 4,
              "contact_hint": [0] * 4}
    ground.update(terrain)
    imu = {"orientation_xyzw": [0.0, 0.0, 0.0, 1.0], "orientation_covariance0": 0.0,
           "angular_velocity_body": [0.0, 0.0, 0.0], "linear_acceleration_body": [0.0, 0.0, params().gravity]}
    joints = {"names": list(fr.JOINTS), "position": np.array(position, float), "velocity": np.zeros(12)}
    for t in (ns(0.0), ns(0.02)):
        p.on_imu(t, **imu)
        p.on_terrain(t, **ground)
        p.on_joint_state(t, **joints)
        r = p.cycle(t)
    return r


CONF_0 = np.array([0.0, 0.0, 0.0, 0.0, math.pi / 4, -math.pi / 4, -math.pi / 4, math.pi / 4, 0, 0, 0, 0])


def test_imu_attitude_a_lifted_shoulder_takes_its_wheel_off_the_support() -> None:
    """Level IMU, flat ground, shoulder_lf lifted to -65 deg (inside its limits): its wheel is
    a3 (cos 45 - cos 65) = 0.114 m above the ground: it is off the ground, carries no load and is
    not a support; the other three carry the weight."""
    q = CONF_0.copy()
    q[6] = -math.radians(65)
    r = _pipeline_cycle(q)
    lf = fr.WHEELS.index("lf")
    assert r.level != UNKNOWN and r.lifted_wheels == ("LF",)
    assert r.model_input.contact_hint[0, lf] == 2
    assert r.output.normal_force[0, lf] == 0.0 and not r.output.in_contact[0, lf]
    assert r.output.normal_force[0].sum() == pytest.approx(params().weight, rel=1e-9)
    clearance = wheel_clearance(params(), q[None], np.zeros((1, 4)), np.zeros((1, 4)), np.zeros((1, 3)))[0]
    assert clearance[lf] == pytest.approx(0.4 * (math.cos(math.pi / 4) - math.cos(math.radians(65))), abs=1e-12)
    # the same rover with the shoulder back at 45 deg: nothing lifted, four wheels carry
    r0 = _pipeline_cycle(CONF_0)
    assert r0.lifted_wheels == () and r0.output.in_contact[0].all()
    # within the tolerance (a 1 cm step under LF) the wheel stays a support
    r1 = _pipeline_cycle(CONF_0, ground_height=[0.0, 0.0, -0.01, 0.0])
    assert r1.lifted_wheels == () and r1.output.normal_force[0, lf] > 0


def test_kinematic_attitude_lifts_the_wheel_its_rest_pose_leaves_up() -> None:
    """E2 with the kinematic attitude through the pipeline: LR rests 6.3 cm above its ground, so it
    leaves the support (no load)."""
    e2 = REPRODUCERS["E2"]
    r = _pipeline_cycle(np.array(e2["joint_position"]), attitude_source="kinematic")
    lr = fr.WHEELS.index("lr")
    assert r.level != UNKNOWN and r.lifted_wheels == ("LR",)
    assert r.output.normal_force[0, lr] == 0.0


# --- joint limits ------------------------------------------------------------------------------

LIMITED = [j for j, (lo, hi) in zip(fr.JOINTS, params().joint_limits) if math.isfinite(lo)]


def _violations() -> list[tuple[str, float, str]]:
    lim = params().joint_limits
    out = []
    for name in LIMITED:
        lo, hi = lim[fr.JOINTS.index(name)]
        out.append((name, lo - 0.01, f"{name} at {lo - 0.01:.4g} rad outside [{lo:.4g}, {hi:.4g}] rad"))
        out.append((name, hi + 0.01, f"{name} at {hi + 0.01:.4g} rad outside [{lo:.4g}, {hi:.4g}] rad"))
    out.append(("shoulder_lf", math.pi, f"shoulder_lf at 3.142 rad outside [{lim[6, 0]:.4g}, {lim[6, 1]:.4g}] rad"))
    for name in ("wheel_rf", "shoulder_rr"):
        out.append((name, 1e17, f"{name} at 1e+17 rad: so large that its sine and cosine have lost all "
                                f"precision (|angle| > {MAX_JOINT_ANGLE:g} rad)"))
    return out


@pytest.mark.parametrize("name,value,reason", _violations())
def test_every_limit_violation_is_unknown_with_its_reason(name: str, value: float, reason: str) -> None:
    q = CONF_0.copy()
    q[fr.JOINTS.index(name)] = value
    r = _pipeline_cycle(q)
    assert r.level == UNKNOWN and r.output is None
    assert r.reason == reason
    # the model refuses the same sample with the same text on both backends (and names it in a batch)
    z = np.zeros((3, 12))
    qs = np.tile(CONF_0, (3, 1))
    qs[1] = q
    inp = ModelInput(joint_position=qs, joint_velocity=z, joint_acceleration=z, ground_height=np.zeros((3, 4)),
                     slope_longitudinal=np.zeros((3, 4)), slope_lateral=np.zeros((3, 4)),
                     contact_hint=np.zeros((3, 4), np.uint8), attitude=np.zeros((3, 3)))
    for backend in ("numba", "numpy"):
        with pytest.raises(InputError) as exc:
            RoverModel(params(), backend=backend).evaluate(inp)
        assert str(exc.value) == f"{reason} (sample 1)"


def test_wheel_spin_is_continuous_up_to_the_precision_bound() -> None:
    q = CONF_0.copy()
    q[8:12] = [2e6, -2e6, 5e8, -5e8]                     # the thesis scenarios reach 2e6 rad
    assert _pipeline_cycle(q).level != UNKNOWN


def test_no_rest_pose_is_reported_with_the_ground_heights() -> None:
    inp = replace(model_input(REPRODUCERS["E3"]), ground_height=np.array([[0.0, 0.9, 0.0, 0.9]]))
    with pytest.raises(AttitudeError, match=r"admit no rest pose.*RF, RR, LF, LR \[0.0000, 0.9000, 0.0000, 0.9000\] m"):
        RoverModel(params()).evaluate(inp)
