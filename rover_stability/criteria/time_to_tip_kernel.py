"""The time to tip, compiled (numba): the sliding window of (t, driving value) samples and its
least-squares fit, written once for criteria.TimeToTip and the level policy
(pipeline/level_policy_kernel.py calls `push` and `predict` per cycle).

The method (peer_criteria's module docstring): the samples of the last ``window`` seconds are
fitted with a polynomial of ``order`` 1 or 2 in the scaled time s = (t - t_newest) / window; the
prediction is the earliest root ahead, 0 where the newest value is <= 0 and +inf with fewer than
``min_samples`` (and 2) samples or no root in (0, horizon]. The normal equations' sums are
accumulated in sample order (oldest first) and solved in closed form (Cramer's rule): the same
operations in the same order as the plain version, criteria/reference/time_to_tip.py (the test
oracle), so both give the same bits.

The window's state: ``window`` (2, C) float64 (row 0 the times, s; row 1 the values), its
samples at columns head .. head + count - 1, oldest first. The caller guarantees room for the
samples it pushes (count + new <= C: `room`).

The configuration as one float64 array (`config_array`): window, horizon, order, min_samples.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from rover_stability.model.kernel import _JIT

#: Positions in the configuration array (config_array).
CFG_WINDOW, CFG_HORIZON, CFG_ORDER, CFG_MIN_SAMPLES = 0, 1, 2, 3
N_CONFIG = 4
#: The window's initial capacity (samples); `room` grows it.
CAPACITY = 256


def config_array(window: float, horizon: float, order: int, min_samples: int) -> np.ndarray:
    """The time-to-tip parameters (TimeToTipConfig's) as the kernels take them: (4,) float64."""
    return np.array([float(window), float(horizon), float(order), float(min_samples)])


def room(window: np.ndarray, head: int, count: int, new: int) -> np.ndarray:
    """``window`` (2, C) itself when it holds count + new samples, else a larger copy with the
    count samples moved to columns head .. (same head)."""
    capacity = window.shape[1]
    if count + new <= capacity:
        return window
    grown = np.empty((2, max(2 * capacity, count + new + head)))
    grown[:, head:head + count] = window[:, head:head + count]
    return grown


@nb.njit(**_JIT)
def earliest_positive_root(c0: float, c1: float, c2: float, horizon: float) -> float:
    """Earliest root tau in (0, horizon] of c0 + c1 tau + c2 tau^2; +inf if none (c0 > 0). A
    negligible c2 (relative 1e-12 over the horizon) is a line."""
    r0 = math.inf
    r1 = math.inf
    if c2 == 0.0 or abs(c2) * horizon ** 2 < 1e-12 * (abs(c0) + abs(c1) * horizon):
        if c1 < 0.0:
            r0 = -c0 / c1
    else:
        disc = c1 * c1 - 4.0 * c2 * c0
        if disc >= 0.0:
            sq = math.sqrt(disc)
            q = -0.5 * (c1 + math.copysign(sq, c1))            # numerically stable pair
            if q != 0.0:
                r0 = q / c2
                r1 = c0 / q
    tau = math.inf
    if r0 > 0.0 and math.isfinite(r0):
        tau = r0
    if r1 > 0.0 and math.isfinite(r1) and r1 < tau:
        tau = r1
    return tau if tau <= horizon else math.inf


@nb.njit(**_JIT)
def fit(window: np.ndarray, head: int, count: int, config: np.ndarray) -> float:
    """The time to tip (s) of the window's count samples from column head (count >= 2, the
    newest's value > 0): the least-squares polynomial's earliest root ahead, 0 where its value
    now is <= 0."""
    w = config[CFG_WINDOW]
    horizon = config[CFG_HORIZON]
    order = int(config[CFG_ORDER])
    last = head + count - 1
    t_new = window[0, last]
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    s4 = 0.0
    b0 = 0.0
    b1 = 0.0
    b2 = 0.0
    for i in range(head, last + 1):
        s = (window[0, i] - t_new) / w
        m = window[1, i]
        p2 = s * s
        s1 += s
        s2 += p2
        b0 += m
        b1 += s * m
        if order == 2:
            p3 = p2 * s
            s3 += p3
            s4 += p3 * s
            b2 += p2 * m
    s0 = float(count)
    if order == 1:
        det = s0 * s2 - s1 * s1
        c0 = (b0 * s2 - s1 * b1) / det
        c1 = (s0 * b1 - s1 * b0) / det
        c1 = c1 / w
        if c0 <= 0.0:
            return 0.0
        if c1 < 0.0:
            root = -c0 / c1
            if root > 0.0 and math.isfinite(root) and root <= horizon:
                return root
        return math.inf
    a, b_, c_, d, e = s0, s1, s2, s3, s4                     # A = [[a b c], [b c d], [c d e]]
    m00, m01, m02 = c_ * e - d * d, b_ * e - d * c_, b_ * d - c_ * c_
    det = a * m00 - b_ * m01 + c_ * m02
    x0 = (b0 * m00 - b_ * (b1 * e - d * b2) + c_ * (b1 * d - c_ * b2)) / det
    x1 = (a * (b1 * e - d * b2) - b0 * m01 + c_ * (b_ * b2 - b1 * c_)) / det
    x2 = (a * (c_ * b2 - b1 * d) - b_ * (b_ * b2 - b1 * c_) + b0 * m02) / det
    x1 = x1 / w                                              # back to tau in seconds
    x2 = x2 / (w * w)
    if x0 <= 0.0:
        return 0.0
    return earliest_positive_root(x0, x1, x2, horizon)


@nb.njit(**_JIT)
def push(window: np.ndarray, head: int, count: int, t: float, value: float, span: float) -> tuple[int, int]:
    """Append the sample (t s, value) and drop the samples older than t - span; returns the new
    (head, count). The caller guarantees a free column (count < C)."""
    capacity = window.shape[1]
    if head + count == capacity:                             # move the window to the front
        for i in range(count):
            window[0, i] = window[0, head + i]
            window[1, i] = window[1, head + i]
        head = 0
    window[0, head + count] = t
    window[1, head + count] = value
    count += 1
    t_min = t - span
    while count > 0 and window[0, head] < t_min:
        head += 1
        count -= 1
    return head, count


@nb.njit(**_JIT)
def predict(window: np.ndarray, head: int, count: int, value: float, config: np.ndarray) -> float:
    """The time to tip after a push of value (the newest sample): 0 where value <= 0, +inf with
    fewer than min_samples (or 2) samples, else `fit`."""
    if value <= 0.0:
        return 0.0
    if count < config[CFG_MIN_SAMPLES] or count < 2:
        return math.inf
    return fit(window, head, count, config)


@nb.njit(**_JIT)
def series(t: np.ndarray, value: np.ndarray, window: np.ndarray, head_count: np.ndarray, config: np.ndarray,
           out: np.ndarray) -> None:
    """criteria.TimeToTip.update over n samples in order: t (n,) s (finite), value (n,); a time
    not after the newest sample's starts a new history, a NaN value gives NaN and is not kept.
    head_count (2,) int64: the window's head and count, advanced in place with ``window``
    (room for n more samples); out (n,) the times to tip (s)."""
    head = head_count[0]
    count = head_count[1]
    span = config[CFG_WINDOW]
    for j in range(t.shape[0]):
        v = value[j]
        if math.isnan(v):
            out[j] = math.nan
            continue
        if count > 0 and t[j] <= window[0, head + count - 1]:
            head = 0
            count = 0
        head, count = push(window, head, count, t[j], v, span)
        out[j] = predict(window, head, count, v, config)
    head_count[0] = head
    head_count[1] = count


def warm() -> None:
    """Compile (or load) this module's kernels for their argument types (kernel_cache)."""
    for order in (1, 2):
        cfg = config_array(1.0, 60.0, order, 5)
        window = np.empty((2, 16))
        t = np.arange(8, dtype=np.float64) * 0.1
        series(t, 1.0 - t, window, np.zeros(2, np.int64), cfg, np.empty(8))
