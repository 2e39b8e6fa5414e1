"""The thesis scenarios (the ten menu cases of main_menu_dynamic.m) as input time series.

See /shared/thesis/scenarios.md for how the configurations were reconstructed. A scenario is
generated at any sample rate over t in [0, 200] s and handed out in the product's conventions
(frames.py): joints in frames.JOINTS order, wheels in physical order RF, RR, LF, LR, REP 103
axes, plus the IMU readings a platform IMU would give (orientation, body angular velocity,
specific force).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rover_stability.model import frames as fr
from rover_stability.model.attitude import (
    HINT_CONTACT,
    HINT_NO_CONTACT,
    angular_motion,
    attitude_to_quaternion_rep,
    listing_attitude_soa,
)
from rover_stability.model.kinematics import attitude_rotation, leg_frames
from rover_stability.model.rover_model import ModelInput
from rover_stability.model.rover_parameters import RoverParams
from rover_stability.scenarios.surfaces import (
    flat,
    flat_then_incline,
    incline,
    random_surface,
    sinusoid,
    step_flat_inclined,
)
from rover_stability.scenarios.trajectories import delay_times, jtraj, wheel_locomotion

#: Configurations (deg), thesis labels: theta2 (R, L) and theta3 (RF, RR, LF, LR); theta1 = 0,
#: theta4 = 0 everywhere. Conf_0 is listed; the others are reconstructed (scenarios.md).
CONFIGURATIONS_DEG: dict[int, tuple[tuple[float, float], tuple[float, float, float, float]]] = {
    0: ((0, 0), (-45, 45, 45, -45)),
    1: ((0, 0), (-45, 45, 45, -45)),
    5: ((0, 0), (-30, 30, 45, -45)),
    6: ((60, 60), (-45, 45, 45, -45)),
    7: ((60, 60), (-60, 60, 60, -60)),
    8: ((0, 0), (-10, 10, 45, -45)),
    9: ((0, 0), (-30, 30, 45, -45)),
    10: ((0, 0), (-10, 10, 10, -10)),
    11: ((0, 0), (-30, 30, 30, -30)),
    12: ((0, 0), (-10, 10, 10, -10)),
    13: ((0, 0), (-30, 30, 30, -30)),
    14: ((0, 0), (-30, 30, 30, -30)),
    15: ((0, 0), (-30, 30, 30, -30)),
}


def configuration(k: int) -> np.ndarray:
    """Conf_k as thesis-leg joints (4, 4) [theta1, theta2, theta3, theta4] in radians."""
    (t2r, t2l), th3 = CONFIGURATIONS_DEG[k]
    q = np.zeros((4, 4))
    q[:, 1] = np.radians([t2r, t2r, t2l, t2l])
    q[:, 2] = np.radians(th3)
    return q


@dataclass(frozen=True)
class ScenarioSpec:
    """One test of one menu case. touch: thesis order RF, RR, LF, LR (1 = in contact)."""

    case: int
    test: int
    title: str
    surface: str
    touch: tuple[int, int, int, int]
    vv: float
    conf_start: int
    conf_end: int
    example: int | None = None
    duration: float = 200.0

    @property
    def name(self) -> str:
        return f"case{self.case:02d}_test{self.test}"


_CASES: list[tuple[int, str, str, tuple[int, int, int, int], list[tuple[float, int, int]], int | None]] = [
    (1, "Wheels motion on flat surface", "flat", (1, 1, 1, 1), [(2, 0, 1), (4, 0, 1), (5, 0, 1)], None),
    (2, "Wheels, RFDJ and RRDJ motion on flat surface", "flat", (1, 1, 1, 1), [(2, 5, 0), (4, 5, 0), (5, 5, 0)], None),
    (3, "Wheels, RCJ and LCJ motion on flat surface", "flat", (1, 1, 1, 1), [(2, 6, 0), (4, 6, 0), (5, 6, 0)], None),
    (
        4,
        "Wheels, RCJ, LCJ, RDJ and LDJ motion on flat surface",
        "flat",
        (1, 1, 1, 1),
        [(2, 7, 0), (4, 7, 0), (5, 7, 0)],
        1,
    ),
    (
        5,
        "Wheels motion on step flat surface",
        "step_flat_inclined",
        (1, 0, 1, 1),
        [(2, 5, 5), (4, 5, 5), (5, 5, 5)],
        None,
    ),
    (
        6,
        "Wheels, RFDJ and RRDJ motions on step flat surface",
        "step_flat_inclined",
        (1, 0, 1, 1),
        [(2, 0, 1), (2, 0, 9), (2, 0, 8)],
        2,
    ),
    (
        7,
        "Wheels, RDJ and LDJ motion on inclined surface",
        "incline",
        (1, 1, 1, 1),
        [(2.5, 0, 1), (2.5, 0, 11), (2.5, 0, 10)],
        3,
    ),
    (
        8,
        "Wheels motion on flat & inclined surface",
        "flat_then_incline",
        (1, 1, 1, 1),
        [(0.5, 0, 0), (0.5, 13, 13), (0.5, 12, 12)],
        4,
    ),
    (9, "Wheels motion on sinusoidal surface", "sinusoid", (1, 1, 1, 1), [(1, 15, 15), (2, 15, 15), (3, 15, 15)], 5),
    (10, "Wheels motion on non-uniform surface", "random", (1, 1, 1, 1), [(0.05, 0, 14), (0.05, 0, 14), (1, 0, 14)], 6),
]


def list_scenarios() -> list[ScenarioSpec]:
    """Every menu case and test (30 scenarios)."""
    out = []
    for case, title, surface, touch, tests, example in _CASES:
        for k, (vv, c0, c1) in enumerate(tests, start=1):
            out.append(ScenarioSpec(case, k, title, surface, touch, float(vv), c0, c1, example))
    return out


def get_scenario(case: int, test: int) -> ScenarioSpec:
    for s in list_scenarios():
        if s.case == case and s.test == test:
            return s
    raise KeyError(f"no scenario case {case} test {test}")


@dataclass
class ScenarioSeries:
    """A scenario as input time series (product conventions, see module docstring).

    t: (N,) s. joint_position/velocity/acceleration: (N, 12). ground_height,
    slope_longitudinal, slope_lateral: (N, 4); contact_hint: (N, 4) uint8.
    attitude: (N, 3) [roll, pitch, yaw] (the listing's kinematic attitude, eqs 2.34-2.60); angular_velocity,
    angular_acceleration: (N, 3) in the gravity-aligned frame; linear_acceleration: (N, 3) of the
    platform centre without gravity (the thesis's a4 theta4'' along the platform's forward axis).
    imu_orientation: (N, 4) x, y, z, w; imu_angular_velocity: (N, 3) body frame;
    imu_linear_acceleration: (N, 3) specific force in the body frame (REP 145).
    """

    spec: ScenarioSpec
    t: np.ndarray
    joint_position: np.ndarray
    joint_velocity: np.ndarray
    joint_acceleration: np.ndarray
    ground_height: np.ndarray
    slope_longitudinal: np.ndarray
    slope_lateral: np.ndarray
    contact_hint: np.ndarray
    attitude: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray
    linear_acceleration: np.ndarray
    imu_orientation: np.ndarray
    imu_angular_velocity: np.ndarray
    imu_linear_acceleration: np.ndarray
    extras: dict = field(default_factory=dict)

    def model_input(self, attitude: str = "given") -> ModelInput:
        """ModelInput of the whole series. attitude 'given' uses the series' attitude and rates;
        'kinematic' lets the model compute the attitude (rates zero)."""
        given = attitude == "given"
        return ModelInput(
            joint_position=self.joint_position,
            joint_velocity=self.joint_velocity,
            joint_acceleration=self.joint_acceleration,
            ground_height=self.ground_height,
            slope_longitudinal=self.slope_longitudinal,
            slope_lateral=self.slope_lateral,
            contact_hint=self.contact_hint,
            attitude=self.attitude if given else None,
            angular_velocity=self.angular_velocity if given else None,
            angular_acceleration=self.angular_acceleration if given else None,
            linear_acceleration=self.linear_acceleration,
        )


def _time_vector(duration: float, rate_hz: float) -> np.ndarray:
    n = int(round(duration * rate_hz))
    return np.arange(n + 1) / rate_hz


def generate(spec: ScenarioSpec, params: RoverParams, rate_hz: float = 1.0) -> ScenarioSeries:
    """The scenario's inputs sampled at rate_hz over [0, duration] (the listing: 1 Hz, 201 samples)."""
    if rate_hz <= 0:
        raise ValueError("rate_hz must be positive")
    t = _time_vector(spec.duration, rate_hz)
    n = len(t)
    a3, a4 = float(params.a[2]), float(params.a[3])
    q0, q1 = configuration(spec.conf_start), configuration(spec.conf_end)
    q, qd, qdd = jtraj(q0, q1, t)  # (N, 4, 4)
    ang, vel, acc, travel = wheel_locomotion(np.array(spec.touch), spec.vv, t, a4)
    q[:, :, 3], qd[:, :, 3], qdd[:, :, 3] = ang, vel, acc
    delay_r, delay_l = delay_times(q0[:, 2], a3, spec.vv)
    base_r = -a3 * np.sin(q0[0, 2]) + a3 * np.sin(q0[1, 2])
    base_l = a3 * np.sin(q0[2, 2]) - a3 * np.sin(q0[3, 2])
    if spec.surface == "flat":
        h, bz, by = flat(t)
    elif spec.surface == "step_flat_inclined":
        h, bz, by = step_flat_inclined(t)
    elif spec.surface == "incline":
        # contacts' positions along the platform (parallel to the slope), from the kinematics
        fr0 = leg_frames(params, q, np.zeros((n, 4)), np.zeros((n, 3)))
        h, bz, by = incline(t, fr0.contact[:, :, 1], travel[:, 0])
    elif spec.surface == "flat_then_incline":
        h, bz, by = flat_then_incline(t, delay_r, delay_l, base_r, base_l)
    elif spec.surface == "sinusoid":
        h, bz, by = sinusoid(t, delay_r, delay_l, base_r, base_l)
    elif spec.surface == "random":
        h, bz, by = random_surface(t, spec.vv)
    else:
        raise ValueError(f"unknown surface {spec.surface!r}")
    hint_t = np.where(np.array(spec.touch)[None, :] == 1, HINT_CONTACT, HINT_NO_CONTACT).astype(np.uint8)
    hint_t = np.repeat(hint_t, n, axis=0)
    # thesis [psi, phi, theta] as the thesis computed it (eqs 2.34-2.60); the model's kinematic
    # attitude is the rest pose, equal to it wherever it puts the four wheels on the ground
    att = listing_attitude_soa(params, q.transpose(1, 2, 0), h.T, bz.T, hint_t.T).T
    dt = 1.0 / rate_hz
    rates = np.gradient(att, dt, axis=0) if n > 2 else np.zeros_like(att)
    accels = np.gradient(rates, dt, axis=0) if n > 2 else np.zeros_like(att)
    w_u, wd_u = angular_motion(att, rates, accels)
    a_fwd = a4 * (qdd[:, 0, 3] - qdd[:, 2, 3]) / 2.0
    R_u = attitude_rotation(att)
    a0_u = a_fwd[:, None] * R_u[:, :, 1]
    g_u = np.array([-params.gravity, 0.0, 0.0])
    # IMU: body = platform frame O_0R; specific force f = R^T (a - g), angular velocity R^T w
    Rt = np.swapaxes(R_u, -1, -2)
    f_body_u = np.einsum("nab,nb->na", Rt, a0_u - g_u)
    w_body_u = np.einsum("nab,nb->na", Rt, w_u)
    att_rep = fr.attitude_to_rep(att)
    return ScenarioSeries(
        spec=spec,
        t=t,
        joint_position=fr.thesis_legs_to_joints(q),
        joint_velocity=fr.thesis_legs_to_joints(qd),
        joint_acceleration=fr.thesis_legs_to_joints(qdd),
        ground_height=fr.wheels_to_physical(h) - 0.0,
        slope_longitudinal=fr.wheels_to_physical(bz),
        slope_lateral=fr.wheels_to_physical(by),
        contact_hint=fr.wheels_to_physical(hint_t),
        attitude=att_rep,
        angular_velocity=fr.vec_to_rep(w_u),
        angular_acceleration=fr.vec_to_rep(wd_u),
        linear_acceleration=fr.vec_to_rep(a0_u),
        imu_orientation=attitude_to_quaternion_rep(att),
        imu_angular_velocity=fr.vec_to_rep(w_body_u),
        imu_linear_acceleration=fr.vec_to_rep(f_body_u),
        extras={"delay_r": delay_r, "delay_l": delay_l, "travel": travel},
    )
