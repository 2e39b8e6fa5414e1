"""The supervisor's Governor without DDS: actions, release debounce and ramp, envelope clamp,
recovery rule, trust, enable (supervisor/governor.py). Values are hand computations from the
configuration, not the governor's own."""
from __future__ import annotations

import math

import pytest

from rover_stability.model.margins import ALARM, OK, UNKNOWN, WARN
from rover_stability.supervisor.governor import (
    Action,
    Governor,
    GovernorConfig,
    Limits,
    Margin,
    Twist,
)

CFG = GovernorConfig(level_warn=0.05, level_alarm=0.02, level_hysteresis=0.005, slow_scale_min=0.3,
                     margin_timeout=0.2, release_time=0.5, release_ramp=0.2, envelope_safety=0.8)
CMD = Twist((1.0, 0.0, 0.0), (0.0, 0.0, 0.5))
DT = 0.02


def released(g: Governor, t0: float = 0.0, value: float = 0.2) -> float:
    """Feed OK margins at 50 Hz with commands until the governor passes at full speed."""
    t = t0
    while True:
        g.on_margin(Margin(t, t, OK, value))
        d = g.step(t, CMD)
        if d.action == Action.PASS and d.command == CMD:
            return t
        t += DT
        assert t < t0 + 5.0


def test_starts_stopped_and_releases_after_release_time_then_ramps() -> None:
    g = Governor(CFG)
    d = g.step(0.0, CMD)
    assert d.action == Action.STOP and d.command is not None and d.command.is_zero
    assert "no margin" in d.reason
    first_nonzero = None
    t = 0.0
    while t < 2.0:
        g.on_margin(Margin(t, t, OK, 0.2))
        d = g.step(t, CMD)
        if first_nonzero is None and d.command is not None and not d.command.is_zero:
            first_nonzero = t
            assert d.action == Action.SLOW and 0 < d.scale < 0.2     # the ramp starts at 0
        t += DT
    assert first_nonzero == pytest.approx(CFG.release_time, abs=DT + 1e-9)
    assert d.action == Action.PASS and d.command == CMD


@pytest.mark.parametrize("level,value,action", [(ALARM, 0.01, Action.STOP), (UNKNOWN, math.nan, Action.STOP),
                                                (WARN, 0.035, Action.SLOW)])
def test_escalation_is_immediate(level: int, value: float, action: Action) -> None:
    g = Governor(CFG)
    t = released(g)
    g.on_margin(Margin(t + DT, t + DT, level, value, edge="REAR"))
    d = g.step(t + DT, CMD)
    assert d.action == action
    if action == Action.SLOW:
        scale = 0.3 + 0.7 * (0.035 - 0.02) / (0.05 - 0.02)       # the ramp of margin_min/W
        assert d.scale == pytest.approx(scale)
        assert d.command is not None
        assert d.command.linear == pytest.approx((scale, 0.0, 0.0))
        assert d.command.angular == pytest.approx((0.0, 0.0, 0.5 * scale))
    else:
        assert d.command is not None and d.command.is_zero


def test_stale_margin_by_arrival_and_by_stamp_stops() -> None:
    g = Governor(CFG)
    t = released(g)
    assert g.step(t + 0.19, CMD).action == Action.PASS
    d = g.step(t + 0.21, CMD)
    assert d.action == Action.STOP and "stale" in d.reason
    g2 = Governor(CFG)
    t = released(g2)
    g2.on_margin(Margin(t - 0.3, t + DT, OK, 0.2))                # fresh arrival, old stamp
    assert g2.step(t + DT, CMD).action == Action.STOP


def test_timer_cycle_publishes_zero_only_while_stopped() -> None:
    g = Governor(CFG)
    assert g.step(0.0, None).command == Twist()
    t = released(g)
    assert g.step(t + DT, None).command is None                    # silent input: silent output


def test_release_needs_the_margin_above_threshold_plus_hysteresis_for_release_time() -> None:
    g = Governor(CFG)
    t = released(g)
    g.on_margin(Margin(t, t, ALARM, 0.01))
    assert g.step(t, CMD).action == Action.STOP
    # WARN at 0.024 (< alarm + hysteresis = 0.025): never released
    for k in range(1, 60):
        tk = t + k * DT
        g.on_margin(Margin(tk, tk, WARN, 0.024))
        assert g.step(tk, CMD).action == Action.STOP
    # at 0.03 for release_time: SLOW (the ramp towards the WARN scale)
    t2 = t + 60 * DT
    k = 0
    while g.step(t2 + k * DT, CMD).action == Action.STOP:
        k += 1
        g.on_margin(Margin(t2 + k * DT, t2 + k * DT, WARN, 0.03))
    assert k * DT == pytest.approx(CFG.release_time + DT, abs=DT + 1e-9)


def test_envelope_limits_the_acceleration_and_the_lateral_acceleration() -> None:
    g = Governor(CFG)
    t = released(g, value=0.2)
    g.on_margin(Margin(t, t, OK, 0.2))
    base = g.step(t, Twist((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))     # the last output: at rest
    assert base.command == Twist()
    lim = Limits(t, t, -4.0, 4.0, -2.0, 2.0, "FRONT", "REAR", "RIGHT", "LEFT", dmargin_dax=-0.066, dmargin_day=0.0)
    g.on_limits(lim)
    t += DT
    g.on_margin(Margin(t, t, OK, 0.2))
    d = g.step(t, Twist((1.0, 0.0, 0.0), (0.0, 0.0, 0.0)))        # 50 m/s^2 asked
    assert d.action == Action.LIMIT and d.limiting_edge == "REAR" and d.limited
    assert d.command is not None
    assert d.command.linear[0] == pytest.approx(0.8 * 4.0 * DT)      # envelope_safety x ax_max x dt
    # lateral: v omega clamped to 0.8 x 2 m/s^2
    for k in range(1, 200):
        tk = t + k * DT
        g.on_margin(Margin(tk, tk, OK, 0.2))
        g.on_limits(Limits(tk, tk, -4.0, 4.0, -2.0, 2.0, "FRONT", "REAR", "RIGHT", "LEFT"))
        d = g.step(tk, Twist((1.0, 0.0, 0.0), (0.0, 0.0, 5.0)))
    assert d.command is not None and d.command.linear[0] == pytest.approx(1.0)
    assert d.command.linear[0] * d.command.angular[2] == pytest.approx(0.8 * 2.0)
    assert d.limiting_edge == "LEFT"


def test_recovery_passes_only_commands_that_raise_the_margin() -> None:
    cfg = GovernorConfig(**{**CFG.__dict__, "allow_recovery": True})
    g = Governor(cfg)
    t = released(g)
    t += DT
    g.on_margin(Margin(t, t, ALARM, 0.01, edge="REAR"))
    # rearing up: the rear edge's margin falls with ax (slope < 0), the rover accelerates at 4.5
    g.on_limits(Limits(t, t, -4.0, 3.5, -2.0, 2.0, "FRONT", "REAR", "RIGHT", "LEFT", measured_x=4.5,
                       dmargin_dax=-0.066, dmargin_day=0.0))
    keep = g.step(t, CMD)                                   # same speed: a = 0 < 4.5: raises the margin
    assert keep.action == Action.LIMIT and keep.command == CMD and "recovery" in keep.reason
    faster = g.step(t + DT, Twist((1.2, 0.0, 0.0), (0.0, 0.0, 0.0)))   # a = 10 > 4.5: lowers it
    assert faster.action == Action.STOP and faster.command is not None and faster.command.is_zero
    g2 = Governor(CFG)                                      # allow_recovery off: STOP
    t = released(g2)
    g2.on_margin(Margin(t + DT, t + DT, ALARM, 0.01))
    assert g2.step(t + DT, CMD).action == Action.STOP


def test_untrusted_publishers_stop_and_disable_passes_through() -> None:
    g = Governor(CFG)
    t = released(g)
    g.set_untrusted("2 publishers on /stability/margin: /a, /b")
    d = g.step(t + DT, CMD)
    assert d.action == Action.STOP and "/a, /b" in d.reason
    g.set_enabled(False)
    d = g.step(t + 2 * DT, CMD)
    assert d.action == Action.PASS and not d.enabled and d.command == CMD and "disabled" in d.reason


def test_a_refused_margin_is_no_margin_and_its_reason_joins_the_stop() -> None:
    """Refused margins (supervisor/trust.py) do not move the governor: it stops once the last
    accepted margin is older than margin_timeout, saying why; an accepted one clears the note."""
    g = Governor(CFG)
    assert "no margin received; margin refused: x" in (g.on_refused("margin refused: x") or g.step(0.0, CMD)).reason
    t = released(g)
    for k in range(1, 20):                      # OK margins refused for 0.38 s: no new margin
        g.on_refused("margin refused: auth_code does not verify")
        d = g.step(t + k * DT, CMD)
        if k * DT <= CFG.margin_timeout - 1e-9:
            assert d.action == Action.PASS, k
        else:
            assert d.action == Action.STOP and "stale" in d.reason and "auth_code does not verify" in d.reason, k
    g.on_margin(Margin(t + 20 * DT, t + 20 * DT, OK, 0.2))
    assert "refused" not in g.step(t + 20 * DT, CMD).reason and g.refusal == ""


@pytest.mark.parametrize("field,value", [("level_alarm", 0.1), ("slow_scale_min", 1.5), ("envelope_safety", 0.0),
                                         ("margin_timeout", 0.0)])
def test_config_is_validated(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        Governor(GovernorConfig(**{**CFG.__dict__, field: value}))


def test_the_commanded_acceleration_is_timed_by_the_command_stamps() -> None:
    """A command delivered late (arrival 60 ms after the last, stamps 20 ms apart) is clamped to
    ax_max x envelope_safety x 20 ms, not x 60 ms."""
    g = Governor(CFG)
    t = released(g)
    g.on_margin(Margin(t, t, OK, 0.2))
    g.step(t, Twist(), command_time=t)
    g.on_limits(Limits(t, t, -4.0, 4.0, -2.0, 2.0, "front", "rear", "right", "left"))
    g.on_margin(Margin(t + 0.06, t + 0.06, OK, 0.2))
    d = g.step(t + 0.06, Twist((1.0, 0.0, 0.0)), command_time=t + DT)
    assert d.command is not None and d.command.linear[0] == pytest.approx(0.8 * 4.0 * DT)
