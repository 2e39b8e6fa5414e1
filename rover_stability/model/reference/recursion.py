"""Plain reference implementation of the thesis's recursion (Rne_base9.m, ch. 3, App. D).

One sample, link by link, in each link's DH frame, with the transposed rotations of
eqs 3.15-3.38 (R_{i}^{i+1} = (R_{i+1}^{i})^T: the OCR of the listing dropped the apostrophes).
Deliberately slow and literal: it shares nothing with the vectorised fast path in dynamics.py
except the parameters, and the tests hold the two to 1e-12.

Differences from the listing, each documented in docs/departures.md:
* the platform's attitude rates enter once (the listing adds q0d twice for the platform link);
* gravity is applied as a load m g on each link and the inertial load is k m a (k = -1
  physical, +1 thesis), instead of folding -g into the base acceleration.
"""
from __future__ import annotations

import math

import numpy as np

from rover_stability.model.rover_parameters import RoverParams

_Z = np.array([0.0, 0.0, 1.0])


def _rotx(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _roty(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rotz(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _dh(theta: float, d: float, a: float, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """DHtransformation.m: rotz(theta) transz(d) transx(a) rotx(alpha) -> (R, pstar) with pstar
    the new origin relative to the old one, in the NEW frame: [a, d sin(alpha), d cos(alpha)]."""
    R = _rotz(theta) @ _rotx(alpha)
    pstar = np.array([a, d * math.sin(alpha), d * math.cos(alpha)])
    return R, pstar


def reference_step(params: RoverParams, q_legs: np.ndarray, qd_legs: np.ndarray, qdd_legs: np.ndarray,
                   attitude: np.ndarray, omega0: np.ndarray, omega0_dot: np.ndarray, a0: np.ndarray,
                   slope_zs: np.ndarray, f_contact_u: np.ndarray, k: float) -> dict[str, np.ndarray]:
    """One sample through the literal recursion.

    q_legs, qd_legs, qdd_legs: (4, 4) per thesis leg [theta1, theta2, theta3, theta4 spin].
    attitude: (3,) thesis [psi, phi, theta]; omega0, omega0_dot, a0: (3,) in U (no gravity in a0).
    slope_zs: (4,) beta_zs; f_contact_u: (4, 3) ground force on each wheel in U; k: inertial sign.
    Returns joint torques Q (4, 4), universal force and moment (3,) in U about the platform centre.
    """
    g_vec = np.array([-params.gravity, 0.0, 0.0])
    psi, phi, th = (float(x) for x in attitude)
    R_u_or = _roty(phi) @ _rotz(th) @ _rotx(psi)
    R_or_ol = np.diag([1.0, -1.0, -1.0])
    m, rc, inertia = params.masses, params.rc, params.inertia
    legs = []
    for leg in range(4):
        sign = 1.0 if leg < 2 else -1.0
        R0 = R_u_or if leg < 2 else R_u_or @ R_or_ol
        q = [float(x) for x in q_legs[leg]]
        theta = [q[0], q[1], q[2] + params.theta_offset[2], -q[0] - q[2] + sign * (float(slope_zs[leg]) - th)]
        qd = [float(x) for x in qd_legs[leg]]
        qdd = [float(x) for x in qdd_legs[leg]]
        # forward recursion: frame 0 is the platform (pstar = 0)
        w = R0.T @ omega0
        wd = R0.T @ omega0_dot
        vd = R0.T @ a0
        Rs, ps, Rabs, fl, nl = [R0], [np.zeros(3)], [R0], [], []
        vdc = np.cross(wd, rc[0]) + np.cross(w, np.cross(w, rc[0])) + vd
        fl.append(m[0] * (R0.T @ g_vec) + k * m[0] * vdc)
        nl.append(k * (inertia[0] @ wd + np.cross(w, inertia[0] @ w)))
        for j in range(4):
            R, pstar = _dh(theta[j], params.d[j], params.a[j], params.alpha[j])
            Rt = R.T
            wd = Rt @ (wd + _Z * qdd[j] + np.cross(w, _Z * qd[j]))
            w = Rt @ (w + _Z * qd[j])
            vd = np.cross(wd, pstar) + np.cross(w, np.cross(w, pstar)) + Rt @ vd
            vdc = np.cross(wd, rc[j + 1]) + np.cross(w, np.cross(w, rc[j + 1])) + vd
            Ra = Rabs[-1] @ R
            Rs.append(R)
            ps.append(pstar)
            Rabs.append(Ra)
            fl.append(m[j + 1] * (Ra.T @ g_vec) + k * m[j + 1] * vdc)
            nl.append(k * (inertia[j + 1] @ wd + np.cross(w, inertia[j + 1] @ w)))
        legs.append({"R": Rs, "p": ps, "Rabs": Rabs, "f": fl, "n": nl})

    Q = np.zeros((4, 4))

    def back(chain: dict[str, list[np.ndarray]], j: int, F_in: np.ndarray, T_in: np.ndarray, R_next: np.ndarray,
             include_link: bool) -> tuple[np.ndarray, np.ndarray]:
        """One backward step at link j (1..4): F_in/T_in are the loads from link j+1 in its frame
        (the moment about o_j), R_next rotates frame j+1 into frame j."""
        pstar = chain["p"][j]
        T = R_next @ (T_in + np.cross(R_next.T @ pstar, F_in))
        F = R_next @ F_in
        if include_link:
            T = T + np.cross(pstar + rc[j], chain["f"][j]) + chain["n"][j]
            F = F + chain["f"][j]
        return F, T

    side_loads = []
    for side in (0, 1):
        front, rear = (0, 1) if side == 0 else (2, 3)
        acc = []
        for leg_i in (front, rear):
            chain = legs[leg_i]
            # tip: the ground force on the wheel at o_4, expressed in frame 4
            F = chain["Rabs"][4].T @ f_contact_u[leg_i]
            T = np.zeros(3)
            F, T = back(chain, 4, F, T, np.eye(3), True)            # wheel link
            Q[leg_i, 3] = -T @ (chain["R"][4].T @ _Z)
            F, T = back(chain, 3, F, T, chain["R"][4], True)          # shoulder link
            Q[leg_i, 2] = -T @ (chain["R"][3].T @ _Z)
            acc.append((F, T))
        chain = legs[front]
        # conjunctional link: both legs' shoulder loads, the link itself counted once
        F = np.zeros(3)
        T = np.zeros(3)
        for leg_i, (Fi, Ti) in zip((front, rear), acc):
            Fx, Tx = back(legs[leg_i], 2, Fi, Ti, legs[leg_i]["R"][3], False)
            F, T = F + Fx, T + Tx
        T = T + np.cross(chain["p"][2] + rc[2], chain["f"][2]) + chain["n"][2]
        F = F + chain["f"][2]
        Q[front, 1] = Q[rear, 1] = -T @ (chain["R"][2].T @ _Z)
        F, T = back(chain, 1, F, T, chain["R"][2], True)              # differential link
        Q[front, 0] = Q[rear, 0] = -T @ (chain["R"][1].T @ _Z)
        side_loads.append((F, T))
    # platform link (frame O_0R): both sides' differential loads; the L side's frame 0 is O_0L
    lr = legs[0]
    FR, TR = side_loads[0]
    FL, TL = side_loads[1]
    R1R, R1L = legs[0]["R"][1], legs[2]["R"][1]
    p0 = lr["p"][0]
    T0 = (R1R @ (TR + np.cross(R1R.T @ p0, FR)) + np.cross(p0 + rc[0], lr["f"][0]) + lr["n"][0]
          + R_or_ol @ R1L @ (TL + np.cross(R1L.T @ p0, FL)))
    F0 = R1R @ FR + lr["f"][0] + R_or_ol @ R1L @ FL
    return {"Q": Q, "force": R_u_or @ F0, "moment": R_u_or @ T0}
