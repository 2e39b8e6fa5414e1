"""The one place where the thesis's frames and labels meet REP 103 and physical labels.

The thesis (Abdo 2006) computes in right-handed frames with x_U up and y_U forward, so
z_U = x_U x y_U points to the physical LEFT, yet it calls the legs on the +z_U side "right".
Its labels are therefore mirrored:

* thesis R legs (RF, RR) are the physical LEFT legs (LF, LR);
* thesis L legs (LF, LR) are the physical RIGHT legs (RF, RR).

REP 103 axes (x forward, y left, z up) are the thesis's axes renamed:
x = y_U, y = z_U, z = x_U. Roll (about x = y_U), pitch (about y = z_U) and yaw (about z = x_U)
keep the thesis's signs; the thesis's attitude rotation A_U_OR = roty(phi) rotz(theta) rotx(psi)
reads Rx(roll) Ry(pitch) Rz(yaw) in REP 103 axes.

Internally the model keeps the thesis's frames and its leg order (RF, RR, LF, LR in the
thesis's labels); everything handed out is converted here.
"""
from __future__ import annotations

import numpy as np

#: Wheel/leg names in the product's order (physical labels, REP 103).
WHEELS: tuple[str, str, str, str] = ("rf", "rr", "lf", "lr")
#: Edges of the support polygon in the product's order.
EDGES: tuple[str, str, str, str] = ("front", "rear", "left", "right")

#: physical_array = thesis_array[..., THESIS_TO_PHYSICAL]  (and the same the other way round:
#: the permutation is an involution). Thesis RF (0) is physical LF (2), thesis RR (1) is
#: physical LR (3), thesis LF (2) is physical RF (0), thesis LR (3) is physical RR (1).
THESIS_TO_PHYSICAL: np.ndarray = np.array([2, 3, 0, 1])
PHYSICAL_TO_THESIS: np.ndarray = THESIS_TO_PHYSICAL

#: Side of each thesis leg: 0 = thesis R side (+z_U, physical left), 1 = thesis L side.
THESIS_LEG_SIDE: np.ndarray = np.array([0, 0, 1, 1])
#: +1 for the thesis's R legs, -1 for its L legs (the listing's `sign`).
THESIS_LEG_SIGN: np.ndarray = np.array([1.0, 1.0, -1.0, -1.0])
#: Front legs in thesis order.
THESIS_LEG_FRONT: np.ndarray = np.array([True, False, True, False])

#: REP 103 vector = thesis vector[..., THESIS_AXES_TO_REP]: (x, y, z) = (y_U, z_U, x_U).
THESIS_AXES_TO_REP: np.ndarray = np.array([1, 2, 0])
#: thesis vector = REP vector[..., REP_AXES_TO_THESIS]: (x_U, y_U, z_U) = (z, x, y).
REP_AXES_TO_THESIS: np.ndarray = np.array([2, 0, 1])
#: REP 103 attitude [roll, pitch, yaw] = thesis [psi, phi, theta][..., THESIS_ATTITUDE_TO_REP].
THESIS_ATTITUDE_TO_REP: np.ndarray = np.array([1, 2, 0])
#: thesis attitude [psi, phi, theta] = REP 103 [roll, pitch, yaw][..., REP_ATTITUDE_TO_THESIS].
REP_ATTITUDE_TO_THESIS: np.ndarray = np.array([2, 0, 1])

# The thesis's "critical right" (its R wheels carry the load, its L wheels lifted) is tipping
# over the PHYSICAL LEFT edge, and its "critical left" over the physical right edge.

#: Product joint order (physical labels). Differential/conjunctional joints are per side.
JOINTS: tuple[str, ...] = (
    "differential_r", "differential_l",
    "conjunctional_r", "conjunctional_l",
    "shoulder_rf", "shoulder_rr", "shoulder_lf", "shoulder_lr",
    "wheel_rf", "wheel_rr", "wheel_lf", "wheel_lr",
)
#: The reconfigurable joints (the configuration advisor's, advisor/): JOINTS without the wheels'
#: spin (differential r/l, conjunctional r/l, the four shoulders).
RECONFIGURABLE_JOINTS: tuple[str, ...] = JOINTS[:8]


def vec_to_rep(v_thesis: np.ndarray) -> np.ndarray:
    """Thesis-frame vectors (..., 3) [x_U up, y_U fwd, z_U left] -> REP 103 (..., 3)."""
    return np.asarray(v_thesis)[..., THESIS_AXES_TO_REP]


def vec_from_rep(v_rep: np.ndarray) -> np.ndarray:
    """REP 103 vectors (..., 3) -> thesis frame (..., 3)."""
    return np.asarray(v_rep)[..., REP_AXES_TO_THESIS]


def wheels_to_physical(a_thesis: np.ndarray) -> np.ndarray:
    """Per-wheel arrays (..., 4) in thesis leg order -> physical order RF, RR, LF, LR."""
    return np.asarray(a_thesis)[..., THESIS_TO_PHYSICAL]


def wheels_from_physical(a_physical: np.ndarray) -> np.ndarray:
    """Per-wheel arrays (..., 4) in physical order -> thesis leg order."""
    return np.asarray(a_physical)[..., PHYSICAL_TO_THESIS]


def joints_to_thesis_legs(q12: np.ndarray) -> np.ndarray:
    """Product joint vectors (..., 12) in JOINTS order -> per-thesis-leg joints (..., 4, 4).

    Output [..., leg, k] with leg in thesis order (RF, RR, LF, LR thesis labels) and
    k = (theta1 differential, theta2 conjunctional, theta3 shoulder, theta4 wheel spin).
    Joint values keep each leg's own DH sign conventions (the thesis's), only labels move:
    the thesis's RF leg is the physical left-front leg, so its theta1 is `differential_l`.
    """
    q12 = np.asarray(q12, dtype=float)
    d_r, d_l, c_r, c_l = q12[..., 0], q12[..., 1], q12[..., 2], q12[..., 3]
    sh = q12[..., 4:8]   # physical RF, RR, LF, LR
    wh = q12[..., 8:12]
    # thesis legs: RF = phys LF, RR = phys LR (side: physical left); LF = phys RF, LR = phys RR.
    diff = np.stack([d_l, d_l, d_r, d_r], axis=-1)
    conj = np.stack([c_l, c_l, c_r, c_r], axis=-1)
    sh_t = sh[..., THESIS_TO_PHYSICAL]
    wh_t = wh[..., THESIS_TO_PHYSICAL]
    return np.stack([diff, conj, sh_t, wh_t], axis=-1)


def thesis_legs_to_joints(q_legs: np.ndarray) -> np.ndarray:
    """Inverse of `joints_to_thesis_legs` (..., 4, 4) -> (..., 12); uses the front legs'
    differential and conjunctional angles (front and rear legs of a side share them)."""
    q_legs = np.asarray(q_legs, dtype=float)
    out = np.empty(q_legs.shape[:-2] + (12,))
    out[..., 0] = q_legs[..., 2, 0]   # differential_r = thesis LF leg's theta1
    out[..., 1] = q_legs[..., 0, 0]   # differential_l = thesis RF leg's theta1
    out[..., 2] = q_legs[..., 2, 1]
    out[..., 3] = q_legs[..., 0, 1]
    out[..., 4:8] = q_legs[..., :, 2][..., THESIS_TO_PHYSICAL]
    out[..., 8:12] = q_legs[..., :, 3][..., THESIS_TO_PHYSICAL]
    return out


def attitude_to_rep(psi_phi_theta: np.ndarray) -> np.ndarray:
    """Thesis attitude [psi (yaw about x_U), phi (roll about y_U), theta (pitch about z_U)]
    (..., 3) -> REP 103 [roll, pitch, yaw] (..., 3). Signs are kept (axes are renamed)."""
    return np.asarray(psi_phi_theta)[..., THESIS_ATTITUDE_TO_REP]


def attitude_from_rep(roll_pitch_yaw: np.ndarray) -> np.ndarray:
    """REP 103 [roll, pitch, yaw] (..., 3) -> thesis [psi, phi, theta] (..., 3)."""
    return np.asarray(roll_pitch_yaw)[..., REP_ATTITUDE_TO_THESIS]
