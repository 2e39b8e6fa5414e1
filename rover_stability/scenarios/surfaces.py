"""The thesis's ground surfaces (GG1, GG2, GG9, GG5, GG7, GG11 of the listing).

Each returns per-wheel elevations (m), longitudinal surface angles beta_zs and lateral angles
beta_ys (rad), arrays (N, 4) in the thesis's leg order. Elevations are along x_U (up).
"""
from __future__ import annotations

import numpy as np

Terrain = tuple[np.ndarray, np.ndarray, np.ndarray]


def flat(t: np.ndarray) -> Terrain:
    """GG1: flat ground at elevation 3 m."""
    n = len(t)
    return np.full((n, 4), 3.0), np.zeros((n, 4)), np.zeros((n, 4))


def step_flat_inclined(t: np.ndarray) -> Terrain:
    """GG2: the thesis's R wheels on flat ground at 3.2 m, its L wheels at 3.0 m on a lateral
    incline of pi/8 (beta_ys)."""
    n = len(t)
    h = np.tile([3.2, 3.2, 3.0, 3.0], (n, 1))
    by = np.tile([0.0, 0.0, np.pi / 8, np.pi / 8], (n, 1))
    return h, np.zeros((n, 4)), by


#: GG9's incline (deg): 0.2 m of elevation over Conf_0's leg base.
INCLINE_DEG = 20.70808185


def incline(t: np.ndarray, longitudinal: np.ndarray, travel: np.ndarray, angle_deg: float = INCLINE_DEG) -> Terrain:
    """GG9, following the incline under each wheel's actual ground position: elevation
    3.0 + (travel + longitudinal position of the contact relative to the first rear contact)
    * sin(angle), beta_zs = -angle (ground rising towards the front).

    longitudinal: (N, 4) position of each contact along the platform's forward axis (m, the
    platform being parallel to the slope); travel: (N,) distance travelled along the slope (m).
    The listing's fixed 3.2/3.0 m are this at t = 0 in Conf_0.
    """
    b = np.radians(angle_deg)
    ref = longitudinal[0, [1, 3]].min()
    h = 3.0 + (travel[:, None] + longitudinal - ref) * np.sin(b)
    n = len(t)
    return h, np.full((n, 4), -b), np.zeros((n, 4))


def flat_then_incline(t: np.ndarray, delay_r: float, delay_l: float, base_r: float, base_l: float,
                      angle: float = np.pi / 6) -> Terrain:
    """GG5: flat until tm = t_end/2, then a 30 deg incline: the front wheels climb at
    slope = base sin(angle) / delay, the rear ones follow after the delay (as printed)."""
    t = np.asarray(t, float)
    tm = t[-1] / 2.0
    slope_r = base_r * np.sin(angle) / delay_r
    slope_l = base_l * np.sin(angle) / delay_l
    h = np.full((len(t), 4), 3.0)
    bz = np.zeros((len(t), 4))
    after = t > tm
    both = t > tm + delay_r
    h[after, 0] = 3.0 + slope_r * (t[after] - tm)
    h[after, 2] = 3.0 + slope_l * (t[after] - tm)
    h[both, 1] = 3.0 + slope_r * (t[both] - delay_r - tm)
    h[both, 3] = 3.0 + slope_l * (t[both] - delay_l - tm)
    bz[after, 0] = -angle
    bz[after, 2] = -angle
    bz[both, 1] = -angle
    bz[both, 3] = -angle
    return h, bz, np.zeros((len(t), 4))


def sinusoid(t: np.ndarray, delay_r: float, delay_l: float, base_r: float, base_l: float,
             amplitude: float = 0.5, n: float = 20.0) -> Terrain:
    """GG7: sinusoidal surface; the rear wheels meet the front wheels' elevations one delay later."""
    t = np.asarray(t, float)
    tr, tl = delay_r, delay_l
    h = np.empty((len(t), 4))
    h[:, 0] = 3 + amplitude * np.sin(np.pi * (t + tr / 2) / (n * tr))
    h[:, 1] = 3 + amplitude * np.sin(np.pi * (t - tr / 2) / (n * tr))
    h[:, 2] = 3 + amplitude * np.sin(np.pi * (t + tl / 2) / (n * tl))
    h[:, 3] = 3 + amplitude * np.sin(np.pi * (t - tl / 2) / (n * tl))
    bz = np.empty((len(t), 4))
    bz[:, 0] = np.arcsin(
        (amplitude * np.sin(np.pi * t / (n * tr)) - amplitude * np.sin(np.pi * (t + tr) / (n * tr))) / base_r
    )
    bz[:, 1] = np.arcsin(
        (amplitude * np.sin(np.pi * (t - tr) / (n * tr)) - amplitude * np.sin(np.pi * t / (n * tr))) / base_r
    )
    bz[:, 2] = np.arcsin(
        (amplitude * np.sin(np.pi * t / (n * tl)) - amplitude * np.sin(np.pi * (t + tl) / (n * tl))) / base_l
    )
    bz[:, 3] = np.arcsin(
        (amplitude * np.sin(np.pi * (t - tl) / (n * tl)) - amplitude * np.sin(np.pi * t / (n * tl))) / base_l
    )
    return h, bz, np.zeros((len(t), 4))


def _gg11_front() -> list[float]:
    v = [3.20] * 17
    v += [round(3.24 + 0.04 * i, 2) for i in range(17)]  # 3.24 .. 3.88
    v += [3.95] + [round(4.00 + 0.05 * i, 2) for i in range(16)]  # 3.95, 4.00 .. 4.75
    v += [round(4.80 + 0.10 * i, 2) for i in range(17)]  # 4.80 .. 6.40
    v += [round(6.60 + 0.20 * i, 2) for i in range(17)]  # 6.60 .. 9.80
    v += [round(10.0 + 0.4 * i, 1) for i in range(16)]  # 10.0 .. 16.0
    v += [round(16.2 + 0.2 * i, 1) for i in range(10)]  # 16.2 .. 18.0
    v += [18.0] * 25
    v += [round(18.05 + 0.05 * i, 2) for i in range(18)]  # 18.05 .. 18.90
    v += [round(19.0 + 0.1 * i, 1) for i in range(11)]  # 19.0 .. 20.0
    v += [20.20, 20.40, 20.60, 20.80, 21.0]
    v += [round(21.30 + 0.30 * i, 2) for i in range(10)]  # 21.30 .. 24.0
    v += [24.0] * 21
    return v


def _gg11_rear() -> list[float]:
    v = [3.20] * 18
    v += [round(3.24 + 0.04 * i, 2) for i in range(16)]  # 3.24 .. 3.84
    v += [3.88, 3.95] + [round(4.00 + 0.05 * i, 2) for i in range(15)]  # .. 4.70
    v += [4.75, 4.80] + [round(4.90 + 0.10 * i, 2) for i in range(15)]  # .. 6.30
    v += [6.40] + [round(6.60 + 0.20 * i, 2) for i in range(16)]  # .. 9.60
    v += [9.80] + [round(10.0 + 0.4 * i, 1) for i in range(16)]  # .. 16.0
    v += [round(16.2 + 0.2 * i, 1) for i in range(10)]  # 16.2 .. 18.0
    v += [18.0] * 23
    v += [round(18.05 + 0.05 * i, 2) for i in range(14)]  # 18.05 .. 18.70
    v += [18.75, 18.80, 18.85, 18.90] + [round(19.0 + 0.1 * i, 1) for i in range(11)]
    v += [20.20, 20.40, 20.60, 20.80, 21.0]
    v += [round(21.30 + 0.30 * i, 2) for i in range(10)]  # 21.30 .. 24.0
    v += [24.0] * 22
    return v


def random_surface_tables() -> np.ndarray:
    """GG11's printed elevation tables (201, 4) at t = 0, 1, ..., 200 s, thesis order
    RF, RR, LF, LR (LF = RF and LR = RR as printed). The rear rows start one sample after the
    front rows but leave the 18.0 m plateau two samples earlier, so they lead after ~134 s (as
    printed; the OCR's '20.40,20.' + '60,20.80' reads 20.60)."""
    front = _gg11_front()
    rear = _gg11_rear()
    if len(front) != 201 or len(rear) != 201:
        raise AssertionError(f"GG11 tables have {len(front)}/{len(rear)} samples")
    return np.array([front, rear, front, rear]).T


def random_surface(t: np.ndarray, vv: float) -> Terrain:
    """GG11: the printed elevation tables, linearly interpolated in time; beta_zs per the listing:
    -asin(dLEG / d(travel)) over each 1 s step (held over the step; 0 after the last)."""
    tab = random_surface_tables()
    grid = np.arange(201, dtype=float)
    t = np.asarray(t, float)
    h = np.stack([np.interp(t, grid, tab[:, k]) for k in range(4)], axis=1)
    travel = vv * 0.5 * grid**2
    dd = np.diff(travel)
    bz_grid = np.zeros((201, 4))
    bz_grid[:-1] = -np.arcsin(np.diff(tab, axis=0) / dd[:, None])
    idx = np.clip(np.floor(t + 1e-9).astype(int), 0, 200)
    return h, bz_grid[idx], np.zeros((len(t), 4))
