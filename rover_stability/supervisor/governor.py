"""The cmd_vel governor of the ``stability_supervisor`` node: plain Python, no ROS, testable
without DDS. The node converts messages at its edge and calls :meth:`Governor.on_margin`,
:meth:`Governor.on_limits` and :meth:`Governor.step`.

Actions (one enum, :class:`Action`; SupervisorState's constants):

======  ===================================================================================
PASS    margin OK (and released): the command passes unchanged
SLOW    WARN: linear and angular velocity times a ramp of margin_min/W between level_alarm
        (``slow_scale_min``) and level_warn (1); also the release ramp after a STOP or SLOW
LIMIT   the envelope changed the command: the change of linear velocity per second (against the
        last output, timed by the commands' header stamps when stamped) clamped to
        envelope_safety x [ax_min, ax_max] and the lateral acceleration v*omega to
        envelope_safety x [ay_min, ay_max]; or, with ``allow_recovery``, a command passed in
        ALARM because it raises the limiting edge's margin
STOP    ALARM, UNKNOWN, no margin yet, a margin older than ``margin_timeout`` (by its header
        stamp against the clock, and by its arrival), or an untrusted margin publisher: zero
        (a refused margin, supervisor/trust.py, is no margin: its reason joins the STOP's)
======  ===================================================================================

Escalation is immediate. Release (to a less restrictive action) only after the margin stayed
above its threshold plus ``level_hysteresis`` (level_alarm to leave STOP, level_warn to leave
SLOW) with a level that allows it for ``release_time``; then the scale ramps linearly to the
new action's scale over ``release_ramp``.

Recovery rule (``allow_recovery``, default off): in ALARM (not UNKNOWN, stale or untrusted),
with fresh limits, a command passes (action LIMIT) when the acceleration it implies raises the
margin of the minimum edge: slope_x (a_cmd - a_x) + slope_y (v omega - a_y) > 0, with a_cmd the
commanded change of linear velocity per second, (a_x, a_y) the measured acceleration and the
slopes dmargin/dax, dmargin/day of AccelerationLimits; any other command is stopped.

The governed command of a cycle without a new command (timer) is zero while STOP, else none
(the input is silent and so is the output: the base's cmd_vel timeout applies).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

from rover_stability.model.margins import ALARM, LEVEL_NAMES, OK, UNKNOWN, WARN


class Action(IntEnum):
    """The supervisor's action (SupervisorState.PASS/SLOW/LIMIT/STOP)."""

    PASS = 0
    SLOW = 1
    LIMIT = 2
    STOP = 3


@dataclass(frozen=True)
class GovernorConfig:
    """Thresholds (m, the monitor's margin per weight), times (s) and factors of the governor."""

    level_warn: float = 0.05
    level_alarm: float = 0.02
    level_hysteresis: float = 0.005
    slow_scale_min: float = 0.3
    margin_timeout: float = 0.2
    release_time: float = 1.0
    release_ramp: float = 1.0
    envelope_safety: float = 0.8
    use_envelope: bool = True
    allow_recovery: bool = False

    def validate(self) -> None:
        """ValueError naming the field of a bad value."""
        for name in ("level_warn", "level_alarm", "level_hysteresis", "release_time", "release_ramp"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: must be finite and >= 0, got {v!r}")
        if self.level_alarm > self.level_warn:
            raise ValueError(f"level_alarm: must not exceed level_warn ({self.level_warn}), got {self.level_alarm}")
        if not 0.0 <= self.slow_scale_min <= 1.0:
            raise ValueError(f"slow_scale_min: must be in [0, 1], got {self.slow_scale_min}")
        if not 0.0 < self.envelope_safety <= 1.0:
            raise ValueError(f"envelope_safety: must be in (0, 1], got {self.envelope_safety}")
        if not (math.isfinite(self.margin_timeout) and self.margin_timeout > 0):
            raise ValueError(f"margin_timeout: must be positive, got {self.margin_timeout}")


@dataclass(frozen=True)
class Margin:
    """What the governor needs of a StabilityMargin: header stamp and arrival time (s, the
    governor's clock), level, minimum margin per weight (m), its edge name, reason."""

    stamp: float
    arrival: float
    level: int
    margin_min_per_weight: float
    edge: str = ""
    reason: str = ""


@dataclass(frozen=True)
class Limits:
    """What the governor needs of an AccelerationLimits (m/s^2; NaN when unknown)."""

    stamp: float
    arrival: float
    ax_min: float
    ax_max: float
    ay_min: float
    ay_max: float
    ax_min_edge: str = ""
    ax_max_edge: str = ""
    ay_min_edge: str = ""
    ay_max_edge: str = ""
    measured_x: float = 0.0
    measured_y: float = 0.0
    dmargin_dax: float = math.nan
    dmargin_day: float = math.nan

    @property
    def known(self) -> bool:
        return not any(math.isnan(v) for v in (self.ax_min, self.ax_max, self.ay_min, self.ay_max))


@dataclass(frozen=True)
class Twist:
    """A velocity command in the base frame: linear (m/s) and angular (rad/s) x, y, z."""

    linear: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angular: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def scaled(self, k: float) -> Twist:
        return Twist(tuple(k * v for v in self.linear), tuple(k * v for v in self.angular))  # type: ignore[arg-type]

    @property
    def is_zero(self) -> bool:
        return not any(self.linear) and not any(self.angular)


ZERO = Twist()


@dataclass(frozen=True)
class Decision:
    """One governor cycle: the command to publish (None: publish nothing) and the state."""

    command: Twist | None
    action: Action
    scale: float
    enabled: bool
    reason: str
    limiting_edge: str
    accel_limits: tuple[float, float] = (math.nan, math.nan)
    lateral_limits: tuple[float, float] = (math.nan, math.nan)
    limited: bool = False
    margin_stamp: float = math.nan
    margin_level: int = UNKNOWN
    margin_min_per_weight: float = math.nan

    def state_key(self) -> tuple[object, ...]:
        """What makes a state change (published at once): action, enabled, reason, edge,
        whether limits apply, the scale to 1e-3."""
        return (self.action, self.enabled, self.reason, self.limiting_edge, self.limited, round(self.scale, 3))


@dataclass
class _Release:
    held: Action = Action.STOP          # the action in force (STOP until the first good margin)
    good_since: float | None = None     # when the release condition started holding
    ramp_start: float | None = None
    ramp_from: float = 0.0


@dataclass
class Governor:
    """The cmd_vel governor (see the module docstring). Times are seconds of one clock (the
    node's); margin and limit stamps are compared with it."""

    config: GovernorConfig = field(default_factory=GovernorConfig)
    enabled: bool = True

    def __post_init__(self) -> None:
        self.config.validate()
        self.margin: Margin | None = None
        self.limits: Limits | None = None
        self.untrusted = ""                 # reason when the margin's publishers are not trusted
        self.refusal = ""                   # why the last margin was refused since the last accepted one
        self._release = _Release()
        self._last_out: Twist = ZERO
        self._last_out_time: float | None = None
        self._command_time = 0.0

    # --- inputs ---------------------------------------------------------------------------------
    def on_margin(self, margin: Margin) -> None:
        self.margin = margin
        self.refusal = ""
        self._update_release(margin)

    def on_refused(self, reason: str) -> None:
        """A margin was refused (supervisor/trust.py): it counts as no margin; the reason is added
        to the STOP's reason once the accepted margin is missing or stale."""
        self.refusal = reason

    def on_limits(self, limits: Limits) -> None:
        self.limits = limits

    def set_untrusted(self, reason: str) -> None:
        self.untrusted = reason

    def set_enabled(self, enabled: bool) -> None:
        if enabled and not self.enabled:
            self._release = _Release()      # start from STOP: release needs a good margin again
        self.enabled = enabled

    # --- the cycle ------------------------------------------------------------------------------
    def raw_action(self, now: float) -> tuple[Action, str]:
        """The action the current margin asks for (before release debouncing) and why."""
        c = self.config
        m = self.margin
        if self.untrusted:
            return Action.STOP, self.untrusted
        refused = f"; {self.refusal}" if self.refusal else ""
        if m is None:
            return Action.STOP, "no margin received" + refused
        age_arrival, age_stamp = now - m.arrival, now - m.stamp
        if age_arrival > c.margin_timeout or age_stamp > c.margin_timeout:
            return Action.STOP, (f"margin stale: stamp {age_stamp:.3f} s, arrival {age_arrival:.3f} s old "
                                 f"(margin_timeout {c.margin_timeout:g} s)" + refused)
        if m.level == UNKNOWN:
            return Action.STOP, f"margin UNKNOWN: {m.reason}"
        if m.level == ALARM:
            return Action.STOP, f"margin ALARM: {m.reason}"
        if m.level == WARN:
            return Action.SLOW, f"margin WARN: {m.reason}"
        return Action.PASS, ""

    def _update_release(self, m: Margin) -> None:
        """Track how long the release condition of the held action holds (on margin arrival)."""
        c = self.config
        r = self._release
        if r.held == Action.STOP:
            ok = m.level in (OK, WARN) and m.margin_min_per_weight > c.level_alarm + c.level_hysteresis
        elif r.held == Action.SLOW:
            ok = m.level == OK and m.margin_min_per_weight > c.level_warn + c.level_hysteresis
        else:
            ok = True
        if not ok:
            r.good_since = None
        elif r.good_since is None:
            r.good_since = m.arrival

    def _held_action(self, now: float, raw: Action) -> tuple[Action, float]:
        """The action in force after debouncing, and the release ramp's scale (1 when none)."""
        c = self.config
        r = self._release
        if raw > r.held:                                   # escalation: at once
            r.held, r.good_since, r.ramp_start = raw, None, None
        elif raw < r.held and r.good_since is not None and now - r.good_since >= c.release_time:
            r.ramp_from = self._scale_of(r.held)
            r.held, r.ramp_start = raw if raw != Action.LIMIT else Action.PASS, now
            r.good_since = None
            if self.margin is not None:
                self._update_release(self.margin)
        ramp = 1.0
        if r.ramp_start is not None:
            k = 1.0 if c.release_ramp <= 0 else (now - r.ramp_start) / c.release_ramp
            if k >= 1.0:
                r.ramp_start = None
            else:
                ramp = r.ramp_from + (1.0 - r.ramp_from) * max(0.0, k)
        return r.held, ramp

    def _scale_of(self, action: Action) -> float:
        if action == Action.STOP:
            return 0.0
        if action == Action.SLOW:
            return self.slow_scale()
        return 1.0

    def slow_scale(self) -> float:
        """slow_scale_min at level_alarm, 1 at level_warn, linear between (the current margin)."""
        c = self.config
        m = self.margin
        if m is None or not math.isfinite(m.margin_min_per_weight):
            return c.slow_scale_min
        span = c.level_warn - c.level_alarm
        k = 1.0 if span <= 0 else (m.margin_min_per_weight - c.level_alarm) / span
        return c.slow_scale_min + (1.0 - c.slow_scale_min) * min(1.0, max(0.0, k))

    def _fresh_limits(self, now: float) -> Limits | None:
        lim = self.limits
        if lim is None or not lim.known:
            return None
        t = self.config.margin_timeout
        if now - lim.arrival > t or now - lim.stamp > t:
            return None
        return lim

    def step(self, now: float, command: Twist | None, command_time: float | None = None) -> Decision:
        """One cycle at time `now` (s): on a new command (`command`) or on the timer (None).
        `command_time`: the command's own time (TwistStamped header stamp, s), which times the
        commanded change of velocity (its arrival time `now` when None): a command source's
        intended acceleration does not change when its messages are delayed."""
        self._command_time = now if command_time is None else command_time
        c = self.config
        m = self.margin
        mstamp = m.stamp if m is not None else math.nan
        mlevel = m.level if m is not None else UNKNOWN
        mvalue = m.margin_min_per_weight if m is not None else math.nan
        edge = m.edge if m is not None else ""
        if not self.enabled:
            self._remember(now, command)
            return Decision(command, Action.PASS, 1.0, False, "disabled: pass-through", edge,
                            margin_stamp=mstamp, margin_level=mlevel, margin_min_per_weight=mvalue)
        raw, reason = self.raw_action(now)
        held, ramp = self._held_action(now, raw)
        if held != raw and raw < held:
            reason = (f"holding {held.name} until the margin stays above "
                      f"{(c.level_alarm if held == Action.STOP else c.level_warn) + c.level_hysteresis:g} m "
                      f"for {c.release_time:g} s" + (f" ({reason})" if reason else ""))
        lim = self._fresh_limits(now)
        if held == Action.STOP:
            if (c.allow_recovery and raw == Action.STOP and mlevel == ALARM and not self.untrusted
                    and lim is not None and command is not None and self._raises_margin(now, command, lim)):
                self._remember(now, command)
                return Decision(command, Action.LIMIT, 1.0, True, f"recovery in ALARM: the command raises the "
                                f"{edge} edge's margin", edge, margin_stamp=mstamp, margin_level=mlevel,
                                margin_min_per_weight=mvalue)
            self._remember(now, ZERO)
            return Decision(ZERO, Action.STOP, 0.0, True, reason, edge, margin_stamp=mstamp, margin_level=mlevel,
                            margin_min_per_weight=mvalue)
        scale = min(self._scale_of(held), ramp)
        action = Action.SLOW if scale < 1.0 else Action.PASS
        if held == Action.PASS and scale < 1.0 and not reason:
            reason = f"release ramp: scale {scale:.2f}"
        accel, lateral = (math.nan, math.nan), (math.nan, math.nan)
        limited = False
        out: Twist | None = None
        if command is not None:
            out = command.scaled(scale) if scale < 1.0 else command
            if lim is not None and c.use_envelope:
                accel = (c.envelope_safety * lim.ax_min, c.envelope_safety * lim.ax_max)
                lateral = (c.envelope_safety * lim.ay_min, c.envelope_safety * lim.ay_max)
                out, limited, lim_edge = self._clamp(now, out, accel, lateral, lim)
                if limited:
                    action, edge = Action.LIMIT, lim_edge
                    reason = reason or f"acceleration limited by the {lim_edge} edge"
        self._remember(now, out)
        return Decision(out, action, scale, True, reason, edge, accel, lateral, limited, mstamp, mlevel, mvalue)

    # --- helpers --------------------------------------------------------------------------------
    def _remember(self, now: float, out: Twist | None) -> None:
        if out is not None:
            self._last_out, self._last_out_time = out, self._command_time

    def _dt(self, now: float) -> float:
        """Time from the last output's command to this command (s; at least 1 ms)."""
        if self._last_out_time is None:
            return math.inf
        return max(self._command_time - self._last_out_time, 1e-3)

    def _clamp(self, now: float, cmd: Twist, accel: tuple[float, float], lateral: tuple[float, float],
               lim: Limits) -> tuple[Twist, bool, str]:
        """The command with its linear acceleration (against the last output) in `accel` and
        v*omega in `lateral`; (twist, changed, edge of the active limit)."""
        dt = self._dt(now)
        v_prev = self._last_out.linear[0]
        v, w = cmd.linear[0], cmd.angular[2]
        edge = ""
        if math.isfinite(dt):
            a = (v - v_prev) / dt
            lo, hi = accel
            if a > hi:
                v, edge = v_prev + hi * dt, lim.ax_max_edge
            elif a < lo:
                v, edge = v_prev + lo * dt, lim.ax_min_edge
        lat = v * w
        lo, hi = lateral
        if v != 0.0 and (lat > hi or lat < lo):
            target = hi if lat > hi else lo
            w = target / v
            edge = edge or (lim.ay_max_edge if lat > hi else lim.ay_min_edge)
        changed = v != cmd.linear[0] or w != cmd.angular[2]
        if not changed:
            return cmd, False, ""
        return Twist((v, cmd.linear[1], cmd.linear[2]), (cmd.angular[0], cmd.angular[1], w)), True, edge

    def _raises_margin(self, now: float, cmd: Twist, lim: Limits) -> bool:
        dt = self._dt(now)
        if not math.isfinite(dt) or math.isnan(lim.dmargin_dax) or math.isnan(lim.dmargin_day):
            return False
        a_cmd = (cmd.linear[0] - self._last_out.linear[0]) / dt
        lat = cmd.linear[0] * cmd.angular[2]
        change = lim.dmargin_dax * (a_cmd - lim.measured_x) + lim.dmargin_day * (lat - lim.measured_y)
        return change > 0.0


def level_name(level: int) -> str:
    return LEVEL_NAMES.get(level, str(level))
