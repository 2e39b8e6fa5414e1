"""Joint trajectories and wheel locomotion of the thesis scenarios (Processes.m, locomotion_DN.m).

Thesis leg order and joint conventions: arrays (N, 4 legs, 4 joints) with joints
[theta1 differential, theta2 conjunctional, theta3 shoulder, theta4 wheel spin].
"""
from __future__ import annotations

import numpy as np

from rover_stability.model.frames import THESIS_LEG_SIGN


def jtraj(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Corke's jtraj with a time vector: quintic from q0 to q1 over [0, max(t)] with zero
    boundary velocity and acceleration. Returns position, velocity, acceleration (N, *q0.shape)."""
    t = np.asarray(t, dtype=float)
    T = float(t.max())
    tau = (t / T).reshape((-1,) + (1,) * np.ndim(q0))
    dq = np.asarray(q1, float) - np.asarray(q0, float)
    s = 6 * tau ** 5 - 15 * tau ** 4 + 10 * tau ** 3
    sd = (30 * tau ** 4 - 60 * tau ** 3 + 30 * tau ** 2) / T
    sdd = (120 * tau ** 3 - 180 * tau ** 2 + 60 * tau) / T ** 2
    return np.asarray(q0, float) + dq * s, dq * sd, dq * sdd


def wheel_locomotion(
    touch: np.ndarray, vv: float, t: np.ndarray, a4: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """locomotion_DN.m: wheels accelerate at vv (m/s^2) from rest; the thesis's L wheels turn with
    the opposite sign. touch: (4,) thesis order. Returns wheel angle, rate, acceleration (N, 4)
    (rad, rad/s, rad/s^2) and the wheels' travel d (N, 4) in metres (positive forwards)."""
    t = np.asarray(t, dtype=float)[:, None]
    sign = THESIS_LEG_SIGN * np.asarray(touch, float)
    acc = sign * vv / a4 * np.ones_like(t)
    vel = sign * vv * t / a4
    ang = sign * vv * 0.5 * t**2 / a4
    travel = np.asarray(touch, float) * vv * 0.5 * t**2 * np.ones((1, 4))
    return ang, vel, acc, travel


def delay_times(theta3: np.ndarray, a3: float, vv: float) -> tuple[float, float]:
    """Delay between the front and rear wheels of each side (locomotion_DN.m, Examples 4-5):
    t_delay = sqrt(wheelbase / (0.5 vv)) with wheelbase = a3 (sin theta3_rear - sin theta3_front)
    for the thesis's R side (and a3 (sin theta3_LF - sin theta3_LR) for its L side).
    theta3: (4,) shoulder angles of the initial configuration, thesis order."""
    base_r = -a3 * np.sin(theta3[0]) + a3 * np.sin(theta3[1])
    base_l = a3 * np.sin(theta3[2]) - a3 * np.sin(theta3[3])
    return float(np.sqrt(base_r / (vv * 0.5))), float(np.sqrt(base_l / (vv * 0.5)))
