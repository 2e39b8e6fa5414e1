"""The time to tip in plain numpy/Python: the test oracle of criteria/time_to_tip_kernel.py
(criteria.TimeToTip and the level policy's compiled fit). The same sums in the same order and the
same closed form as the kernel, so the two give the same bits (test_criteria checks it).

`TimeToTip` here is the per-sample predictor as criteria.TimeToTip was before it was compiled;
`fit_time_to_tip` fits r windows at once (numpy), `_fit_one` one window (scalar code).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from rover_stability.criteria.peer_criteria import TimeToTipConfig, warn_early


def _earliest_positive_root(coef: np.ndarray, horizon: float) -> float:
    """Earliest root tau in (0, horizon] of c0 + c1 tau (+ c2 tau^2); +inf if none. c0 > 0."""
    c0, c1 = float(coef[0]), float(coef[1])
    c2 = float(coef[2]) if len(coef) > 2 else 0.0
    roots: list[float] = []
    if c2 == 0.0 or abs(c2) * horizon ** 2 < 1e-12 * (abs(c0) + abs(c1) * horizon):
        if c1 < 0.0:
            roots.append(-c0 / c1)
    else:
        disc = c1 * c1 - 4.0 * c2 * c0
        if disc >= 0.0:
            sq = math.sqrt(disc)
            q = -0.5 * (c1 + math.copysign(sq, c1))            # numerically stable pair
            if q != 0.0:
                roots.extend([q / c2, c0 / q])
    pos = [x for x in roots if x > 0.0 and math.isfinite(x)]
    if not pos:
        return math.inf
    tau = min(pos)
    return tau if tau <= horizon else math.inf


def _window_sums(s: np.ndarray, m: np.ndarray, order: int) -> np.ndarray:
    """(..., 3 * order + 2, W) running sums along the samples (np.cumsum: in sample order) of
    s^0 .. s^(2 order) and s^0 m .. s^order m (s, m: (..., W))."""
    powers = [np.ones_like(s), s]
    for _ in range(2, 2 * order + 1):
        powers.append(powers[-1] * s)
    terms = powers + [powers[k] * m for k in range(order + 1)]
    return np.cumsum(np.stack(terms, axis=-2), axis=-1)


def _fit_coefficients(S: list[Any], B: list[Any], order: int, window: float) -> list[Any]:
    """The least-squares polynomial's coefficients in tau (s) from the normal equations'
    sums (Cramer's rule, written once for Python floats and numpy arrays alike, so both give
    the same bits): S[k] = sum s^k, B[k] = sum s^k m, s = tau / window."""
    if order == 1:
        det = S[0] * S[2] - S[1] * S[1]
        c = [(B[0] * S[2] - S[1] * B[1]) / det, (S[0] * B[1] - S[1] * B[0]) / det]
    else:
        a, b_, c_, d, e = S[0], S[1], S[2], S[3], S[4]      # A = [[a b c], [b c d], [c d e]]
        m00, m01, m02 = c_ * e - d * d, b_ * e - d * c_, b_ * d - c_ * c_
        det = a * m00 - b_ * m01 + c_ * m02
        x0 = (B[0] * m00 - b_ * (B[1] * e - d * B[2]) + c_ * (B[1] * d - c_ * B[2])) / det
        x1 = (a * (B[1] * e - d * B[2]) - B[0] * m01 + c_ * (b_ * B[2] - B[1] * c_)) / det
        x2 = (a * (c_ * B[2] - B[1] * d) - b_ * (b_ * B[2] - B[1] * c_) + B[0] * m02) / det
        c = [x0, x1, x2]
    scale = 1.0
    out = []
    for ck in c:                                             # back to tau in seconds
        out.append(ck / scale)
        scale = scale * window
    return out


def _root_of(coef0: Any, coef1: Any, horizon: float) -> Any:
    """_earliest_positive_root of a line c0 + c1 tau (c0 > 0), for floats and arrays alike."""
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.where(coef1 < 0.0, -coef0 / coef1, np.inf)
    return np.where((root > 0.0) & np.isfinite(root) & (root <= horizon), root, np.inf)


def fit_time_to_tip(s: np.ndarray, m: np.ndarray, count: np.ndarray, config: TimeToTipConfig) -> np.ndarray:
    """The time to tip (r,) s of r windows at once, as TimeToTip.update computes each: the
    least-squares polynomial of config.order through the window's samples, its earliest root
    ahead (0 where the fitted margin now is <= 0, +inf without a root in (0, horizon]).

    s: (r, W) scaled times tau / window (oldest first; the newest 0), m: (r, W) margins,
    count: (r,) samples per row (the first count entries). The sums accumulate in sample order
    and the solve is one closed form, so a row gives the same bits here as alone in
    TimeToTip.update (pipeline.batch relies on it)."""
    order = int(config.order)
    sums = _window_sums(s, m, order)
    last = np.asarray(count, dtype=np.intp) - 1
    at = np.take_along_axis(sums, last[:, None, None], axis=-1)[:, :, 0]
    n_s = 2 * order + 1
    coef = _fit_coefficients([at[:, k] for k in range(n_s)], [at[:, n_s + k] for k in range(order + 1)],
                             order, config.window)
    if order == 1:
        root = _root_of(coef[0], coef[1], config.horizon)
    else:
        root = np.array([_earliest_positive_root(np.array(row), config.horizon)
                         for row in zip(*(c.tolist() for c in coef))])
    return np.where(coef[0] <= 0.0, 0.0, root)


def _fit_one(s: np.ndarray, m: np.ndarray, config: TimeToTipConfig) -> float:
    """fit_time_to_tip of one window (s, m: (W,)): the same sums (np.cumsum, in sample order),
    the same closed form and root, in scalar code."""
    order = int(config.order)
    powers = [s]
    for _ in range(2, 2 * order + 1):
        powers.append(powers[-1] * s)
    S = [float(len(s))] + [float(np.cumsum(p)[-1]) for p in powers]
    B = [float(np.cumsum(m)[-1])] + [float(np.cumsum(powers[k] * m)[-1]) for k in range(order)]
    coef = _fit_coefficients(S, B, order, config.window)
    if coef[0] <= 0.0:
        return 0.0
    if order == 2:
        return _earliest_positive_root(np.array(coef), config.horizon)
    c0, c1 = coef
    if c1 < 0.0:
        root = -c0 / c1
        if root > 0.0 and math.isfinite(root) and root <= config.horizon:
            return root
    return math.inf


class _SampleWindow:
    """(t, margin) samples in arrival order in two growing numpy buffers: appending and dropping
    the oldest are O(1), and the window is a view (no list -> array copy per update)."""

    def __init__(self, capacity: int = 256) -> None:
        self._t = np.empty(capacity)
        self._m = np.empty(capacity)
        self._head = 0
        self._tail = 0

    def __len__(self) -> int:
        return self._tail - self._head

    def clear(self) -> None:
        self._head = self._tail = 0

    def last_t(self) -> float:
        return float(self._t[self._tail - 1])

    def append(self, t: float, m: float) -> None:
        if self._tail == len(self._t):
            n = len(self)
            if n * 2 > len(self._t):                           # more than half full: grow
                self._t = np.concatenate([self._t[self._head:self._tail], np.empty(len(self._t))])
                self._m = np.concatenate([self._m[self._head:self._tail], np.empty(len(self._m))])
            else:                                              # move the window to the front
                self._t[:n] = self._t[self._head:self._tail]
                self._m[:n] = self._m[self._head:self._tail]
            self._head, self._tail = 0, n
        self._t[self._tail] = t
        self._m[self._tail] = m
        self._tail += 1

    def drop_before(self, t_min: float) -> None:
        """Drop the oldest samples with t < t_min."""
        t = self._t
        while self._head < self._tail and t[self._head] < t_min:
            self._head += 1

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, margin) views of the window (valid until the next append)."""
        return self._t[self._head:self._tail], self._m[self._head:self._tail]


class TimeToTip:
    """Causal time-to-tip predictor (see the module docstring for the method).

    update(t, margin) per sample (t in s, strictly increasing; a time not after the previous one
    starts a new history, as after a replay restart); margin in any unit (the root does not
    depend on it). A NaN margin (UNKNOWN cycle) returns NaN and is not added to the history.
    """

    def __init__(self, config: TimeToTipConfig | None = None) -> None:
        self.config = config or TimeToTipConfig()
        self.config.validate()
        self.reset()

    def reset(self) -> None:
        self._window = _SampleWindow()
        self.value = math.inf

    def update(self, t: float, margin: float) -> float:
        """Advance to time t (s) with the driving margin; returns the predicted time to tip (s)."""
        t = float(t)
        margin = float(margin)
        if not math.isfinite(t):
            raise ValueError(f"time-to-tip: non-finite time {t!r}")
        if math.isnan(margin):
            self.value = math.nan
            return self.value
        w = self._window
        if len(w) and t <= w.last_t():
            w.clear()
        w.append(t, margin)
        c = self.config
        w.drop_before(t - c.window)
        if margin <= 0.0:
            self.value = 0.0
            return self.value
        if len(w) < c.min_samples:
            self.value = math.inf
            return self.value
        tw, m = w.arrays()
        s = (tw - t) / c.window                                # scaled tau in [-1, 0]
        if s[0] >= 0.0:                                        # np.ptp(s) <= 0: s increases, s[-1] = 0
            self.value = math.inf
            return self.value
        self.value = _fit_one(s, m, c)
        return self.value

    def run(self, t: np.ndarray, margin: np.ndarray) -> np.ndarray:
        """Time to tip (N,) s for a series, as repeated `update` calls from a fresh history."""
        t = np.asarray(t, dtype=float)
        margin = np.asarray(margin, dtype=float)
        if t.shape != margin.shape or t.ndim != 1:
            raise ValueError("time-to-tip: t and margin must be 1-D arrays of the same length")
        self.reset()
        out = np.empty(len(t))
        for i in range(len(t)):
            out[i] = self.update(t[i], margin[i])
        return out

    def warn(self, time_to_tip: np.ndarray | float) -> np.ndarray:
        """The WARN-early rule with this config's warn_time."""
        return warn_early(time_to_tip, self.config.warn_time)
