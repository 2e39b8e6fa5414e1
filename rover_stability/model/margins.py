"""Critical moments (thesis eqs 5.1-5.12), stability margins and the alarm level.

Two margins, by dynamics convention (rover_model.py chooses):

* `physical`: the exact moment of the applied load about each edge of the actual support
  polygon (support.py), minimum over the edges; ALARM (reached) whenever the support has fewer
  than three wheels or no non-negative normal-force distribution balances the load (tipping,
  `is_tipping`), with the reason of `support_alarm_reason`. The margin is then at most zero, so
  the rule "reached -> ALARM" below covers it.
* `thesis`: the listing's four fixed edges and critical moments (below), kept so that every
  printed chapter-5 number stays.

Thesis frames (U: x up, y forward, z = the thesis's right = physical left) and edges in the
thesis's terms: front, rear, thesis-right (its R wheels carry the load: the rover tips over the
PHYSICAL LEFT side), thesis-left (tips over the physical right side). model.py maps them.

The critical moment of an edge is the universal moment when only that edge's two wheels carry
the load (contact.pair_forces), taken about the axis the rover tips about: z_U (lateral) for the
front and rear edges, y_U (longitudinal) for the side edges. The criterion: the universal moment
must not reach a critical moment. The signed margin of an edge is
    margin = sigma (MU - Crit) . axis
with sigma chosen so that it is positive while the wheels that would lift still press on the
ground: it equals the moment those wheels' normal forces supply about the edge (e.g. the rear
wheels' load times the wheelbase for the front edge) and is zero when they have lost contact.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from rover_stability.model import vec3

#: U axis index of each edge's tipping moment (front, rear: z_U; thesis-right/left: y_U).
EDGE_MOMENT_AXIS: np.ndarray = np.array([2, 2, 1, 1])
#: sigma per edge in thesis frames: the moment (about the edge's axis) of an upward force at the
#: wheels that lift: rear wheels (y < 0) for the front edge -> +; front wheels for the rear edge
#: -> -; thesis-L wheels (z < 0) for the thesis-right edge -> -; thesis-R wheels -> +.
EDGE_SIGMA: np.ndarray = np.array([1.0, -1.0, -1.0, 1.0])

class Level(enum.IntEnum):
    """The alarm level (the LEVEL_* constants of StabilityMargin.msg; tested equal)."""

    OK = 0
    WARN = 1
    ALARM = 2
    UNKNOWN = 3


OK, WARN, ALARM, UNKNOWN = Level.OK, Level.WARN, Level.ALARM, Level.UNKNOWN
LEVEL_NAMES: dict[int, str] = {level: level.name for level in Level}


def critical_moments(applied_moment: np.ndarray, contact_points: np.ndarray, normals: np.ndarray,
                     edge_forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Critical moments per edge.

    applied_moment: (N, 3) total applied moment about the U origin; contact_points, normals:
    (N, 4, 3); edge_forces: (N, 4, 4) normal forces each edge assumes (contact.pair_forces).
    Returns (critical (N, 4) N*m about each edge's axis, critical moment vectors (N, 4, 3)).
    """
    crit, vec = _critical_moments(vec3.soa(np.asarray(applied_moment, float)),
                                  vec3.soa(np.asarray(contact_points, float)),
                                  vec3.soa(np.asarray(normals, float)),
                                  np.asarray(edge_forces, float).transpose(1, 2, 0))
    return crit.T, vec3.aos(vec)


#: (edge, axis) positions of each edge's critical moment in the vectors (3, 4 edges, N).
_EDGE_COMPONENT = (EDGE_MOMENT_AXIS, np.arange(4))


def _critical_moments(applied_moment: np.ndarray, contact_points: np.ndarray, normals: np.ndarray,
                      edge_forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`critical_moments` on component-first, sample-last arrays: applied moment (3, N), contact
    points and normals (3, 4, N), edge forces (4 edges, 4 wheels, N). Returns the critical
    moments (4 edges, N) and the vectors (3, 4 edges, N)."""
    m = vec3.cross(contact_points[:, None], edge_forces[None] * normals[:, None])   # (3, 4 e, 4 w, N)
    vec = applied_moment[:, None] + (m[:, :, 0] + m[:, :, 1] + m[:, :, 2] + m[:, :, 3])
    return vec[_EDGE_COMPONENT], vec


def universal_about_edges(universal_moment: np.ndarray) -> np.ndarray:
    """The universal moment's component about each edge's axis (N, 4)."""
    return universal_moment[:, EDGE_MOMENT_AXIS]


def margins(universal_moment: np.ndarray, critical: np.ndarray) -> np.ndarray:
    """Signed margins (N, 4) N*m, positive = stable, per edge (thesis edge order)."""
    return EDGE_SIGMA * (universal_about_edges(universal_moment) - critical)


def _margins(universal_moment: np.ndarray, critical: np.ndarray) -> np.ndarray:
    """`margins` on sample-last arrays: universal moment (3, N), critical (4, N) -> (4, N)."""
    return _EDGE_SIGMA_COLUMN * (universal_moment.take(EDGE_MOMENT_AXIS, axis=0) - critical)


_EDGE_SIGMA_COLUMN = EDGE_SIGMA[:, None]


#: Relative tolerance of `is_tipping`: a balance residual above this times the weight (N, and
#: N*m per metre for the moment rows) means no non-negative distribution balances the load (the
#: solver's feasible solutions leave residuals of ~1e-13 of the weight).
TIPPING_TOLERANCE = 1e-9


def is_tipping(balance_residual: np.ndarray, weight: float) -> np.ndarray:
    """(N,) bool: no non-negative normal-force distribution balances the load, read from the
    support-plane balance residual (N, 3) (N, N*m, N*m) the contact solver leaves."""
    r = np.abs(np.asarray(balance_residual, float))
    out: np.ndarray = (r > TIPPING_TOLERANCE * weight).any(axis=-1)
    return out


def support_alarm_reason(n_support: int, tipping: bool, edge: str) -> str:
    """Why the level is ALARM whatever the thresholds (physical convention), "" when the
    thresholds decide. n_support: the wheels that may carry load; tipping: `is_tipping`; edge:
    the name of the edge with the minimum margin (support.PAIR_NAMES, e.g. "rr-lf")."""
    if n_support == 0:
        return "airborne"
    if n_support == 1:
        return "no support: 1 wheel"
    if n_support == 2:
        return f"knife-edge support {edge}"
    if tipping:
        return f"tipping about the {edge} edge: no non-negative normal-force distribution balances the load"
    return ""


@dataclass
class LevelConfig:
    """Alarm level thresholds on the minimum margin per weight (m).

    warn: WARN at or below this; alarm: ALARM at or below this (ALARM also whenever a margin has
    reached zero: the universal moment reached a critical moment). hysteresis: a level is left
    only once the margin is this far above its threshold. min_duration: a lower level is entered
    only after its condition has held this long (s); escalation is immediate.
    """

    warn: float = 0.05
    alarm: float = 0.02
    hysteresis: float = 0.005
    min_duration: float = 0.5
    reached_tolerance: float = 1e-9

    def validate(self) -> None:
        for name in ("warn", "alarm", "hysteresis", "min_duration", "reached_tolerance"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ValueError(f"level parameter '{name}' must be a finite number, got {v!r}")
        if self.hysteresis < 0 or self.min_duration < 0:
            raise ValueError("level parameters 'hysteresis' and 'min_duration' must not be negative")
        if self.alarm > self.warn:
            raise ValueError(f"level parameter 'alarm' ({self.alarm}) must not exceed 'warn' ({self.warn})")


class LevelMonitor:
    """Stateful level with hysteresis and a minimum duration, one sample at a time: the rule the
    level policy applies (its compiled form: pipeline/level_policy_kernel.decide_rows, tested
    against this class cycle by cycle) and RoverModel.levels' own."""

    def __init__(self, config: LevelConfig) -> None:
        config.validate()
        self.config = config
        self.reset()

    def reset(self) -> None:
        self.level: int = UNKNOWN
        self._pending: int | None = None
        self._pending_since = 0.0

    def _raw(self, margin_min_pw: float, reached: bool) -> tuple[int, int]:
        """(level by thresholds, level the current level may fall to under hysteresis)."""
        c = self.config
        if reached or margin_min_pw <= c.alarm:
            raw = ALARM
        elif margin_min_pw <= c.warn:
            raw = WARN
        else:
            raw = OK
        # with hysteresis: to leave ALARM the margin must exceed alarm + h, to leave WARN warn + h
        if reached or margin_min_pw <= c.alarm + c.hysteresis:
            hyst = ALARM
        elif margin_min_pw <= c.warn + c.hysteresis:
            hyst = WARN
        else:
            hyst = OK
        return raw, hyst

    def update(self, t: float, margin_min_pw: float, reached: bool) -> int:
        """Advance to time t (s) with the minimum margin per weight (m); returns the level."""
        raw, hyst = self._raw(margin_min_pw, reached)
        if self.level == UNKNOWN or raw >= self.level:
            self.level = raw
            self._pending = None
            return self.level
        target = max(raw, hyst) if hyst < self.level else self.level
        if target >= self.level:
            self._pending = None
            return self.level
        if self._pending != target:
            self._pending = target
            self._pending_since = t
        if t - self._pending_since >= self.config.min_duration:
            self.level = target
            self._pending = None
        return self.level

    def run(self, t: np.ndarray, margin_min_pw: np.ndarray, reached: np.ndarray) -> np.ndarray:
        """Levels (N,) for a time series, as repeated `update` calls."""
        out = np.empty(len(t), dtype=np.uint8)
        for i in range(len(t)):
            out[i] = self.update(float(t[i]), float(margin_min_pw[i]), bool(reached[i]))
        return out
