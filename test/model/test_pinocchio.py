"""Cross-check of the Newton-Euler model (dynamics.py) against Pinocchio's rnea.

Pinocchio computes d'Alembert inverse dynamics, i.e. dynamics.py's physical convention (k = -1).
It is an independent implementation: a floating-base kinematic tree built from RoverParams
(rover_stability/pinocchio_model.py), its own kinematics and spatial-algebra recursion.

Sign relation of the base wrench (derived here, checked below). pin.rnea's free-flyer entries
are the wrench W_b the "free-flyer joint" must exert on the platform so that the rover moves as
prescribed. Newton-Euler for the whole rover (moments about the platform origin O, whose
velocity is zero in this model, so dH_O/dt = Σ (c × m a_c + I ω̇ + ω × I ω)):
    Σ m a_c = Σ m g + Σ F_ground + F_b
    Σ (c × m a_c + I ω̇ + ω × I ω) = Σ c × m g + Σ p × F_ground + M_b.
dynamics.universal_wrench with k = -1 sums the applied loads m g - m a_c and -(I ω̇ + ω × I ω)
and the ground forces:  U_F = Σ (m g - m a_c) + Σ F_ground = -F_b, and likewise U_M = -M_b.
So universal wrench = - (Pinocchio's base wrench): the universal wrench is the resultant the
platform "lacks" (what the rest of the world would have to take), the base wrench the one that
would have to be supplied. A static, fully supported rover has both zero.
"""
from __future__ import annotations

import math

import numpy as np

# Pinocchio (PyPI 'pin', requirements/test.in, pinned): a broken install must fail here, not skip
import pinocchio as pin  # noqa: E402
import pytest
from model_helpers import random_states

from rover_stability.model import dynamics as dyn  # noqa: E402
from rover_stability.model import kinematics as kin  # noqa: E402
from rover_stability.model.reference import pinocchio_model as pm  # noqa: E402
from rover_stability.model.reference.recursion import reference_step  # noqa: E402
from rover_stability.model.rover_parameters import load_params  # noqa: E402

N_STATES = 300
TOL = 1e-9

CONF0_THETA3 = np.array([-math.pi / 4, math.pi / 4, math.pi / 4, -math.pi / 4])


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def rpm(params):
    return pm.build_model(params)


def ours(params, s, convention="physical"):
    frames = kin.leg_frames(params, s["q"], s["slope"], s["attitude"])
    motion = dyn.forward_recursion(frames, s["qd"], s["qdd"], s["omega0"], s["omega0_dot"], s["a0"])
    loads = dyn.link_loads(params, frames, motion, convention)
    Q = dyn.joint_torques(frames, loads, s["f_contact"])
    W = dyn.universal_wrench(loads, frames.contact, s["f_contact"])
    return frames, loads, Q, W


def theirs(rpm, s, i, data=None):
    return pm.rover_rnea(rpm, s["attitude"][i], s["omega0"][i], s["omega0_dot"][i], s["a0"][i],
                         s["q"][i], s["qd"][i], s["qdd"][i], s["slope"][i], s["f_contact"][i], data=data)


def test_model_structure(params, rpm):
    m = rpm.model
    assert m.nq == 7 + 12 and m.nv == 6 + 12 and m.njoints == 1 + 1 + 12
    assert sum(y.mass for y in m.inertias) == pytest.approx(params.total_mass, abs=1e-12)
    assert np.allclose(m.gravity.linear, [-params.gravity, 0.0, 0.0])
    assert pm.wheel_inertia_is_spin_invariant(params)


def test_kinematics_match_leg_frames(params, rpm):
    """pin's frames reproduce leg_frames's DH frames 0..3 and the contact points (frame 4 origin);
    pin's frame 4 is turned by the spin angle, so only its z axis (= z3) is compared."""
    s = random_states(50, seed=11)
    frames = kin.leg_frames(params, s["q"], s["slope"], s["attitude"])
    data = rpm.model.createData()
    for i in range(50):
        st = pm.pin_state(rpm, data, s["attitude"][i], s["omega0"][i], s["omega0_dot"][i], s["a0"][i],
                          s["q"][i], s["qd"][i], s["qdd"][i], s["slope"][i], s["f_contact"][i])
        pin.updateFramePlacements(rpm.model, data)
        for leg in range(4):
            for j in range(4):
                oMf = data.oMf[int(rpm.dh_frame[leg, j])]
                np.testing.assert_allclose(oMf.rotation, frames.R[i, leg, j], atol=1e-12)
                np.testing.assert_allclose(oMf.translation, frames.o[i, leg, j], atol=1e-12)
            oMf4 = data.oMf[int(rpm.dh_frame[leg, 4])]
            np.testing.assert_allclose(oMf4.rotation[:, 2], frames.R[i, leg, 4, :, 2], atol=1e-12)
        np.testing.assert_allclose(st.contact, frames.contact[i], atol=1e-12)


def test_random_states_match_pinocchio(params, rpm):
    """Fast path (physical convention, k = -1) vs pin.rnea over many random states."""
    s = random_states(N_STATES, seed=2024)
    _, _, Q, W = ours(params, s, "physical")
    data = rpm.model.createData()
    eq = ef = em = 0.0
    scale = 0.0
    for i in range(N_STATES):
        r = theirs(rpm, s, i, data)
        eq = max(eq, np.abs(Q[i] - r.Q).max())
        ef = max(ef, np.abs(W.force[i] + r.base_force).max())     # universal = - base wrench
        em = max(em, np.abs(W.moment[i] + r.base_moment).max())
        scale = max(scale, np.abs(r.Q).max())
    print(f"\n{N_STATES} random states: max |ΔQ| = {eq:.2e} N·m, max |ΔF| = {ef:.2e} N, "
          f"max |ΔM| = {em:.2e} N·m (torques up to {scale:.1f} N·m)")
    assert scale > 10.0          # the states are not trivial
    assert eq < TOL and ef < TOL and em < TOL


def test_reference_recursion_matches_pinocchio(params, rpm):
    """The literal link-by-link recursion agrees with Pinocchio as well (a few states)."""
    s = random_states(20, seed=7)
    for i in range(20):
        ref = reference_step(params, s["q"][i], s["qd"][i], s["qdd"][i], s["attitude"][i], s["omega0"][i],
                             s["omega0_dot"][i], s["a0"][i], s["slope"][i], s["f_contact"][i], k=-1.0)
        r = theirs(rpm, s, i)
        np.testing.assert_allclose(ref["Q"], r.Q, rtol=0, atol=TOL)
        np.testing.assert_allclose(ref["force"], -r.base_force, rtol=0, atol=TOL)
        np.testing.assert_allclose(ref["moment"], -r.base_moment, rtol=0, atol=TOL)


def test_thesis_convention_differs_from_pinocchio(params, rpm):
    """The check has teeth: the thesis's convention (k = +1) does NOT match d'Alembert."""
    s = random_states(20, seed=5)
    _, _, Q, W = ours(params, s, "thesis")
    worst = max(np.abs(Q[i] - theirs(rpm, s, i).Q).max() for i in range(20))
    assert worst > 1.0


def test_thesis_inertial_terms_are_physical_negated(params):
    s = random_states(100, seed=3)
    frames = kin.leg_frames(params, s["q"], s["slope"], s["attitude"])
    motion = dyn.forward_recursion(frames, s["qd"], s["qdd"], s["omega0"], s["omega0_dot"], s["a0"])
    th = dyn.link_loads(params, frames, motion, "thesis")        # k = +1
    ph = dyn.link_loads(params, frames, motion, "physical")      # k = -1
    f_grav = params.masses[None, None, :, None] * np.array([-params.gravity, 0.0, 0.0])
    np.testing.assert_allclose(th.moment_gravity, ph.moment_gravity, rtol=0, atol=1e-12)
    np.testing.assert_allclose(th.moment_inertial, -ph.moment_inertial, rtol=0, atol=1e-12)
    np.testing.assert_allclose(th.moment_torque, -ph.moment_torque, rtol=0, atol=1e-12)
    np.testing.assert_allclose(th.force - f_grav, -(ph.force - f_grav), rtol=0, atol=1e-12)
    np.testing.assert_allclose(th.torque, -ph.torque, rtol=0, atol=1e-12)
    assert np.abs(ph.moment_inertial).max() > 0.1 and np.abs(ph.moment_torque).max() > 0.01


def test_static_conf0_flat_ground(params, rpm):
    """Conf_0 at rest on flat ground, 12 kg × 3.63 / 4 = 10.89 N up on each wheel: the base
    wrench vanishes and the joint torques match, including a by-hand value of the shoulder torque."""
    n_w = params.weight / 4.0
    assert n_w == pytest.approx(10.89, abs=1e-9)
    q = np.zeros((1, 4, 4))
    q[0, :, 2] = CONF0_THETA3
    z3 = np.zeros((1, 3))
    s = {"attitude": z3, "omega0": z3, "omega0_dot": z3, "a0": z3, "q": q, "qd": np.zeros_like(q),
         "qdd": np.zeros_like(q), "slope": np.zeros((1, 4)),
         "f_contact": np.tile([n_w, 0.0, 0.0], (1, 4, 1))}
    frames, _, Q, W = ours(params, s, "physical")
    r = theirs(rpm, s, 0)
    np.testing.assert_allclose(frames.contact[0, 0], [-0.05 - 0.4 / math.sqrt(2), 0.4 / math.sqrt(2), 0.2],
                               atol=1e-12)                    # thesis fact 6: RF at (-0.333, 0.283, 0.2)
    np.testing.assert_allclose(r.base_force, 0.0, atol=1e-12)
    np.testing.assert_allclose(r.base_moment, 0.0, atol=1e-12)
    np.testing.assert_allclose(W.force[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(W.moment[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(Q[0], r.Q, rtol=0, atol=1e-12)
    # By hand, thesis RF leg: the shoulder axis is z_U through (0, 0, d1); wheel centre and contact
    # lie a3 sin 45° forward of it, the shoulder's COM half as far. The actuator holds the wheel's
    # net upward load (N - m4 g) minus the shoulder's weight: Q3 = a3 s (N - m4 g) - (a3/2) s m3 g,
    # positive about +z_U (it turns the wheel down, i.e. lifts the platform). The rear leg needs
    # the opposite torque; the L side's axes are z of O_0L = -z_U, so its signs flip again:
    # [+, -, -, +]. Front/rear symmetry leaves the differential and conjunctional joints
    # unloaded, and the ground force passes through the wheel axis (no wheel torque).
    g, m3, m4, a3 = params.gravity, params.masses[3], params.masses[4], params.a[2]
    s45 = math.sin(math.pi / 4)
    q3_hand = a3 * s45 * (n_w - m4 * g) - 0.5 * a3 * s45 * m3 * g
    assert q3_hand == pytest.approx(2.0534, abs=1e-4)
    np.testing.assert_allclose(r.Q[:, 2], [q3_hand, -q3_hand, -q3_hand, q3_hand], atol=1e-12)
    np.testing.assert_allclose(r.Q[:, [0, 1, 3]], 0.0, atol=1e-12)


def test_benchmark_inputs(params):
    # timing belongs to `rover-stability bench`, not to a unit test
    model, data, q, v, a, fext = pm.benchmark_inputs(params, seed=1)
    tau = pin.rnea(model, data, q, v, a, fext)
    assert tau.shape == (model.nv,) and np.all(np.isfinite(tau))
