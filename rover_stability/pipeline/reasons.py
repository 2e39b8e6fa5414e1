"""Why a cycle is not OK, as data (pure Python, no ROS): the reason codes, the :class:`Reason`
record, and the ONE function that words them (:func:`reason_text`).

Every WARN, ALARM or UNKNOWN cycle carries one or more reasons, most important first (the level
policy's order: the time-to-tip warning, then the support's alarm, then the driving minimum; the
inputs in the order joint state, IMU, terrain). StabilityMargin publishes the text of all of them
(``reason``) and the first as data: ``reason_code`` (the REASON_* constants of
StabilityMargin.msg, equal to :class:`ReasonCode`; test_reasons checks it), ``reason_edge`` and
``reason_value`` (:func:`message_value`).

A :class:`Reason` holds what its text needs:

* ``edge``: the support edge (a wheel pair of support.PAIR_NAMES such as "rf-lr", or a side of
  frames.EDGES such as "right") for a level reason; for an input reason the field, joint or wheel
  it is about ("orientation", "wheel_rf", "lf"); "" when none;
* ``value``: the number it is about, in the unit of its code (a margin in the criterion's unit,
  m or rad; a time to tip, an age or a gap in s; a count; a stamp in int ns); NaN when none;
* ``limit``: the threshold or expectation it broke (s, a count, the last accepted stamp in ns);
* ``detail``: the criterion of a margin reason (config.Criterion), the field of a non-finite
  joint value, the JointState name of a missing joint, or a model / support-plane / internal
  error's own message.
"""
from __future__ import annotations

import enum
import math
from collections.abc import Iterable
from typing import NamedTuple

from rover_stability.model.frames import EDGES
from rover_stability.model.margins import support_alarm_reason
from rover_stability.model.support import PAIR_NAMES, RECTANGLE_PAIRS
from rover_stability.pipeline.stamps import format_stamp, seconds


class ReasonCode(enum.IntEnum):
    """StabilityMargin.reason_code (the REASON_* constants of the message, same values)."""

    NONE = 0
    # --- the level of a known cycle ---
    BELOW_ALARM = 1           # the driving minimum holds the level at ALARM (threshold, hysteresis)
    BELOW_WARN = 2            # the driving minimum holds the level at WARN
    TIME_TO_TIP = 3           # WARN early: the predicted time to tip is below time_to_tip_warn
    TIPPING = 4               # no non-negative normal-force distribution balances the load
    KNIFE_EDGE = 5            # two wheels may carry load
    ONE_WHEEL = 6             # one wheel may carry load
    AIRBORNE = 7              # no wheel may carry load
    NO_SUPPORT_POLYGON = 8    # a peer criterion without a support polygon
    MODEL_ERROR = 9           # the model refused the cycle's inputs
    SUPPORT_PLANE_ERROR = 10  # no support plane under the wheels
    # --- joint states ---
    NO_JOINT_STATES = 20
    JOINT_STATES_STALE = 21
    JOINT_STATES_BACKWARDS = 22
    JOINT_STATES_NOT_NUMERIC = 23
    JOINT_STATES_WRONG_SIZE = 24
    JOINT_STATES_NO_VELOCITY = 25
    JOINT_NAME_TWICE = 26
    JOINT_MISSING = 27
    JOINT_NOT_FINITE = 28
    JOINT_ACCELERATION_PENDING = 29
    # --- imu ---
    NO_IMU = 30
    IMU_NOT_BEFORE = 31
    IMU_STALE = 32
    IMU_BACKWARDS = 33
    IMU_NOT_NUMERIC = 34
    IMU_WRONG_SIZE = 35
    IMU_NOT_FINITE = 36
    IMU_NO_ORIENTATION = 37
    IMU_BAD_QUATERNION = 38
    # --- terrain ---
    NO_TERRAIN = 40
    TERRAIN_NOT_BEFORE = 41
    TERRAIN_STALE = 42
    TERRAIN_BACKWARDS = 43
    TERRAIN_NOT_NUMERIC = 44
    TERRAIN_WRONG_SIZE = 45
    TERRAIN_NOT_FINITE = 46
    TERRAIN_BAD_HINT = 47
    # --- the node ---
    NO_GRID_MAP = 60          # the elevation map (terrain_source grid_map, docs/grid_map_terrain.md)
    GRID_MAP_NOT_BEFORE = 61
    GRID_MAP_STALE = 62
    GRID_MAP_BACKWARDS = 63
    GRID_MAP_BAD = 64         # a map that cannot be used (detail: why)
    GRID_MAP_FRAME = 65       # the map's frame is not the odometry's (detail: the frames)

    NO_ODOMETRY = 70
    ODOMETRY_NOT_BEFORE = 71
    ODOMETRY_STALE = 72
    ODOMETRY_BACKWARDS = 73
    ODOMETRY_NOT_NUMERIC = 74
    ODOMETRY_WRONG_SIZE = 75
    ODOMETRY_NOT_FINITE = 76
    ODOMETRY_BAD_QUATERNION = 77

    INACTIVE = 50
    INTERNAL_ERROR = 51


class Reason(NamedTuple):
    """One reason (see the module docstring for the fields)."""

    code: ReasonCode
    edge: str = ""
    value: float = math.nan
    limit: float = math.nan
    detail: str = ""


#: the input kind each per-kind code is about (its text's first word)
_KIND: dict[ReasonCode, str] = {}
for _code in ReasonCode:
    if 20 <= _code < 30:
        _KIND[_code] = "joint_states"
    elif 30 <= _code < 40:
        _KIND[_code] = "imu"
    elif 40 <= _code < 50:
        _KIND[_code] = "terrain"
    elif 60 <= _code < 70:
        _KIND[_code] = "grid_map"
    elif 70 <= _code < 80:
        _KIND[_code] = "odometry"

#: the codes whose value and limit are stamps (int ns): "stamp went backwards"
STAMP_CODES = frozenset((ReasonCode.JOINT_STATES_BACKWARDS, ReasonCode.IMU_BACKWARDS, ReasonCode.TERRAIN_BACKWARDS,
                         ReasonCode.GRID_MAP_BACKWARDS, ReasonCode.ODOMETRY_BACKWARDS))
#: the level reasons of a known cycle (the others make it UNKNOWN)
LEVEL_CODES = frozenset(c for c in ReasonCode if 1 <= c < 20)

#: the support reasons -> the supporting wheels margins.support_alarm_reason words them from
_SUPPORT_COUNT = {ReasonCode.AIRBORNE: 0, ReasonCode.ONE_WHEEL: 1, ReasonCode.KNIFE_EDGE: 2, ReasonCode.TIPPING: 3}
NO_SUPPORT_TEXT = "no support polygon (fewer than two wheels can support the rover)"
_SIDE_OF_PAIR = {PAIR_NAMES[int(p)]: side for side, p in zip(EDGES, RECTANGLE_PAIRS.tolist())}
#: config.Criterion value -> (what the margin text calls it, its unit)
_CRITERION_WORDS = {"thesis": ("margin", "m"), "dynamic_margin": ("dynamic_margin", "m"),
                    "static_margin": ("static_margin", "m"), "energy_margin": ("energy_margin", "m"),
                    "force_angle": ("force_angle / weight", "rad")}


def edge_phrase(edge: str) -> str:
    """'<name> edge' of a margin reason: a side ("right edge"), a side's wheel pair with its
    side ("right edge (rf-rr)"), a diagonal ("rf-lr edge"), or "no edge"."""
    if edge in EDGES:
        return f"{edge} edge"
    side = _SIDE_OF_PAIR.get(edge)
    if side is not None:
        return f"{side} edge ({edge})"
    return f"{edge or 'no'} edge"


def _text(r: Reason) -> str:
    c = r.code
    kind = _KIND.get(c, "")
    if c in (ReasonCode.BELOW_ALARM, ReasonCode.BELOW_WARN):
        what, unit = _CRITERION_WORDS[r.detail or "thesis"]
        return f"minimum {what} {r.value:.4f} {unit} at the {edge_phrase(r.edge)}"
    if c == ReasonCode.TIME_TO_TIP:
        return f"time to tip {r.value:.2f} s below {r.limit:g} s"
    if c in _SUPPORT_COUNT:                    # worded by the model (margins.support_alarm_reason)
        return support_alarm_reason(_SUPPORT_COUNT[c], c == ReasonCode.TIPPING, r.edge)
    if c == ReasonCode.NO_SUPPORT_POLYGON:
        return NO_SUPPORT_TEXT
    if c in (ReasonCode.MODEL_ERROR, ReasonCode.SUPPORT_PLANE_ERROR):
        return r.detail
    if c in (ReasonCode.NO_JOINT_STATES, ReasonCode.NO_IMU, ReasonCode.NO_TERRAIN, ReasonCode.NO_GRID_MAP,
             ReasonCode.NO_ODOMETRY):
        return f"no {kind} received"
    if c in (ReasonCode.IMU_NOT_BEFORE, ReasonCode.TERRAIN_NOT_BEFORE, ReasonCode.GRID_MAP_NOT_BEFORE,
             ReasonCode.ODOMETRY_NOT_BEFORE):
        return f"no {kind} at or before the joint-state stamp"
    if c in (ReasonCode.JOINT_STATES_STALE, ReasonCode.IMU_STALE, ReasonCode.TERRAIN_STALE, ReasonCode.GRID_MAP_STALE,
             ReasonCode.ODOMETRY_STALE):
        return f"{kind} older than {r.limit:g} s (age {r.value:.3f} s)"
    if c in STAMP_CODES:
        return (f"{kind} stamp went backwards ({format_stamp(int(r.value))} s after the last accepted "
                f"{format_stamp(int(r.limit))} s)")
    if c in (ReasonCode.JOINT_STATES_NOT_NUMERIC, ReasonCode.IMU_NOT_NUMERIC, ReasonCode.TERRAIN_NOT_NUMERIC,
             ReasonCode.ODOMETRY_NOT_NUMERIC):
        return f"{kind} {r.edge} is not numeric"
    if c == ReasonCode.JOINT_STATES_WRONG_SIZE:
        return f"joint_states has {int(r.limit)} names but {int(r.value)} {r.edge}"
    if c in (ReasonCode.IMU_WRONG_SIZE, ReasonCode.TERRAIN_WRONG_SIZE, ReasonCode.ODOMETRY_WRONG_SIZE):
        return f"{kind} {r.edge} has {int(r.value)} values, expected {int(r.limit)}"
    if c == ReasonCode.JOINT_STATES_NO_VELOCITY:
        return "joint_states has no velocity"
    if c == ReasonCode.JOINT_NAME_TWICE:
        return f"joint_states has the name '{r.edge}' twice"
    if c == ReasonCode.JOINT_MISSING:
        return f"joint_states lacks joint '{r.edge}'" + (f" (name '{r.detail}')" if r.detail else "")
    if c == ReasonCode.JOINT_NOT_FINITE:
        return f"joint_states {r.detail} of joint '{r.edge}' is not finite"
    if c == ReasonCode.JOINT_ACCELERATION_PENDING:
        note = "first joint state" if math.isnan(r.value) else f"estimator reset after a gap of {r.value:.3f} s"
        return f"estimating joint accelerations ({note})"
    if c == ReasonCode.IMU_NOT_FINITE:
        return f"imu {r.edge} is not finite"
    if c == ReasonCode.IMU_NO_ORIENTATION:
        return "imu has no orientation (orientation_covariance[0] = -1)"
    if c == ReasonCode.IMU_BAD_QUATERNION:
        return f"imu {r.detail}"
    if c == ReasonCode.TERRAIN_NOT_FINITE:
        return f"terrain {r.detail} is not finite at wheel {r.edge}"
    if c == ReasonCode.TERRAIN_BAD_HINT:
        return f"terrain contact_hint must be 0, 1 or 2, got {r.value:g} at wheel {r.edge}"
    if c in (ReasonCode.GRID_MAP_BAD, ReasonCode.GRID_MAP_FRAME):
        return r.detail
    if c == ReasonCode.ODOMETRY_NOT_FINITE:
        return "odometry pose is not finite"
    if c == ReasonCode.ODOMETRY_BAD_QUATERNION:
        return f"odometry orientation is not a unit quaternion (|q| = {r.value:.6f})"
    if c == ReasonCode.INACTIVE:
        return "stability_monitor inactive"
    if c == ReasonCode.INTERNAL_ERROR:
        return f"internal error in {r.detail}"
    return ""


def reason_text(reasons: Iterable[Reason]) -> str:
    """The published text of a cycle's reasons: each worded by its code, joined by "; "
    ("" for none: an OK cycle). The one place a reason is worded."""
    return "; ".join(_text(r) for r in reasons)


def message_value(reason: Reason) -> float:
    """StabilityMargin.reason_value of a reason: its value as a float, a stamp in s."""
    if reason.code in STAMP_CODES:
        return seconds(int(reason.value))
    return float(reason.value)


def support_reason(n_support: int, tipping: bool, edge: str) -> Reason | None:
    """The reason a support of `n_support` wheels (or a tipping rover, about the minimum's
    `edge`) is ALARM whatever the thresholds (physical convention; margins.support_alarm_reason
    words it), None when the thresholds decide."""
    if n_support == 0:
        return Reason(ReasonCode.AIRBORNE)
    if n_support == 1:
        return Reason(ReasonCode.ONE_WHEEL)
    if n_support == 2:
        return Reason(ReasonCode.KNIFE_EDGE, edge)
    if tipping:
        return Reason(ReasonCode.TIPPING, edge)
    return None
