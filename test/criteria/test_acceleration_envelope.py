"""The admissible acceleration envelope (criteria/acceleration_envelope.py) against bisection on the
model: for every state, along x and y, the first acceleration (from the measured one outwards)
where margin_min_per_weight reaches the level, found by a grid scan and bisection on
RoverModel.step alone, must equal the envelope's bound to 1e-6 m/s^2."""
from __future__ import annotations

import functools
import math
from dataclasses import fields, replace

import numpy as np
import pytest
from model_helpers import params, scenario, static_input

from rover_stability.criteria.acceleration_envelope import (
    acceleration_envelope,
    heading_frame_input,
    unknown_envelope,
)
from rover_stability.model.rover_model import ModelInput, RoverModel

LEVEL = 0.02
SCAN_STEP = 0.02       # m/s^2: grid of the reference scan
SCAN_LIMIT = 28.0      # m/s^2 from the measured acceleration (the envelope searches 30)


@functools.cache
def model(convention: str = "physical") -> RoverModel:
    return RoverModel(params(), convention)


def g_min(m: RoverModel, inp: ModelInput, a: np.ndarray) -> float:
    with np.errstate(all="ignore"):
        out = m.step(replace(inp, linear_acceleration=a[None, :]))
    return float(out.margin_min_per_weight[0]) - LEVEL


def reference_bound(m: RoverModel, inp: ModelInput, a0: np.ndarray, axis: int, direction: float,
                    want_positive_after: bool) -> float:
    """First s along `direction` where g changes sign to (g > 0 if want_positive_after else
    g <= 0), by a grid scan and bisection to 1e-10; offset from a0 (inf when none in the scan)."""
    def g(s: float) -> float:
        a = a0.copy()
        a[axis] += direction * s
        return g_min(m, inp, a)

    def hit(v: float) -> bool:
        return v > 0 if want_positive_after else v <= 0

    # the grid in one batch call (the model's evaluate equals its step sample by sample,
    # test_kernel / test_model_api), then bisection between the last miss and the first hit
    steps = np.arange(1, int(SCAN_LIMIT / SCAN_STEP) + 1) * SCAN_STEP
    grid = np.repeat(a0[None, :], len(steps), axis=0)
    grid[:, axis] += direction * steps
    batch = ModelInput(**{f.name: None if getattr(inp, f.name) is None
                          else np.repeat(getattr(inp, f.name), len(steps), axis=0) for f in fields(inp)})
    with np.errstate(all="ignore"):
        values = m.evaluate(replace(batch, linear_acceleration=grid)).margin_min_per_weight - LEVEL
    hits = np.flatnonzero(values > 0 if want_positive_after else values <= 0)
    if not hits.size:
        return direction * math.inf
    k = int(hits[0])
    lo, hi = (float(steps[k - 1]) if k else 0.0), float(steps[k])
    while hi - lo > 1e-10:
        mid = 0.5 * (lo + hi)
        if hit(g(mid)):
            hi = mid
        else:
            lo = mid
    return direction * 0.5 * (lo + hi)


def random_states(seed: int, n: int) -> list[ModelInput]:
    """Non-symmetric states around the thesis configurations: joints, rough terrain, tilted and
    turning platforms, contact hints, the measured acceleration; some with the wheels'
    acceleration (linear_acceleration None) or the kinematic attitude."""
    rng = np.random.default_rng(seed)
    base = scenario(1, 1, 20.0).model_input()
    m = model()
    keep: list[ModelInput] = []
    while len(keep) < n:
        i = int(rng.integers(len(base)))
        s = ModelInput(
            joint_position=base.joint_position[i:i + 1] + rng.normal(0, 0.15, (1, 12)),
            joint_velocity=rng.normal(0, 1.0, (1, 12)), joint_acceleration=rng.normal(0, 2.0, (1, 12)),
            ground_height=rng.normal(0, 0.03, (1, 4)), slope_longitudinal=rng.normal(0, 0.1, (1, 4)),
            slope_lateral=rng.normal(0, 0.1, (1, 4)),
            contact_hint=rng.choice(np.array([0, 1, 2], np.uint8), size=(1, 4), p=[0.6, 0.3, 0.1]),
            attitude=np.array([[rng.normal(0, 0.15), rng.normal(0, 0.15), 0.0]]),
            angular_velocity=rng.normal(0, 0.5, (1, 3)), angular_acceleration=rng.normal(0, 1.0, (1, 3)),
            linear_acceleration=rng.normal(0, 1.5, (1, 3)))
        if rng.random() < 0.15:
            s = replace(s, attitude=None)
        if rng.random() < 0.15:
            s = replace(s, linear_acceleration=None)
        try:
            with np.errstate(all="ignore"):
                m.step(s)
        except ValueError:
            continue
        keep.append(s)
    return keep


def check_against_bisection(m: RoverModel, inp: ModelInput) -> str:
    env = acceleration_envelope(m, inp, LEVEL)
    inp = heading_frame_input(m, inp, m.step(inp))
    a0 = env.measured
    inside = g_min(m, inp, a0) > 0
    for axis, ax_env in ((0, env.x), (1, env.y)):
        c = a0[axis]
        if inside:
            hi = reference_bound(m, inp, a0, axis, +1.0, want_positive_after=False)
            lo = reference_bound(m, inp, a0, axis, -1.0, want_positive_after=False)
            for got, want in ((ax_env.hi, c + hi), (ax_env.lo, c + lo)):
                if math.isinf(want):
                    # the scan saw no crossing: the envelope's bound is beyond the scan or unbounded
                    assert abs(got - c) > SCAN_LIMIT - SCAN_STEP, (axis, got, want)
                else:
                    assert got == pytest.approx(want, abs=1e-6), (axis, got, want)
            assert ax_env.lo < c < ax_env.hi
        else:
            up = reference_bound(m, inp, a0, axis, +1.0, want_positive_after=True)
            down = reference_bound(m, inp, a0, axis, -1.0, want_positive_after=True)
            if math.isinf(up) and math.isinf(down):
                # no admissible acceleration within the scan: none at all, or beyond it
                assert (math.isnan(ax_env.lo) and math.isnan(ax_env.hi)) or min(
                    abs(v - c) for v in (ax_env.lo, ax_env.hi)) > SCAN_LIMIT - SCAN_STEP
                continue
            entry = up if abs(up) <= abs(down) else down
            bound = ax_env.lo if entry > 0 else ax_env.hi
            assert bound == pytest.approx(c + entry, abs=1e-6), (axis, bound, c + entry)
            # (the far side of that interval is not compared: outside the alarm level the current
            # model's one-wheel fallbacks make the admissible set disconnected)
    return "inside" if inside else "outside"


def test_conf0_flat_by_hand() -> None:
    """Conf_0 at rest on flat ground: margin_rear / W = (L/2 - a h / g) (the rear wheels'
    pitch balance, hand computation: m/W at a = 0 is L/2 = 0.2828 m, falling by h/g per m/s^2),
    so ax_max = (L/2 - level) g / h and ax_min = -ax_max by symmetry; ay likewise with B/2."""
    m = model()
    inp = static_input()
    out = m.step(inp)
    half_length = float(out.margin_per_weight[0, 1])       # rear margin per weight at rest
    h_over_g = (half_length - float(m.step(replace(inp, linear_acceleration=np.array([[1.0, 0, 0]])))
                                    .margin_per_weight[0, 1]))
    env = acceleration_envelope(m, inp, LEVEL)
    assert env.ax_max == pytest.approx((half_length - LEVEL) / h_over_g, abs=1e-9)
    assert env.ax_min == pytest.approx(-env.ax_max, abs=1e-9)
    assert env.ay_min == pytest.approx(-env.ay_max, abs=1e-9)
    assert (env.x.edge_hi, env.x.edge_lo) == (1, 0)        # forward: the REAR edge, braking: FRONT
    # the 5 m/s^2 step of the closed-loop test is outside: the rover rears up (departures.md)
    assert 3.0 < env.ax_max < 5.0
    for axis_env in (env.x, env.y):
        assert axis_env.lo < 0 < axis_env.hi


def test_heading_frame_input_is_the_models_own() -> None:
    """heading_frame_input (attitude [roll, pitch, 0], the acceleration the model used in the
    heading frame: for linear_acceleration None the model's a4 theta4'' vector) gives the model's
    output unchanged, for given and kinematic attitudes, with and without a heading."""
    m = model()
    states = random_states(3, 40)
    rng = np.random.default_rng(4)
    states += [replace(s, attitude=s.attitude + np.array([[0, 0, rng.uniform(-3, 3)]]))
               for s in states[:10] if s.attitude is not None]
    for inp in states:
        out = m.step(inp)
        again = m.step(heading_frame_input(m, inp, out))
        np.testing.assert_allclose(again.margin, out.margin, atol=1e-9)
        np.testing.assert_allclose(again.normal_force, out.normal_force, atol=1e-9)


def test_envelope_equals_bisection_on_random_states() -> None:
    """Physical convention, states with at least three wheels on the ground at the measured
    acceleration (the range may reach lifted wheels): on one- and two-wheel supports the current
    model's fallback margins jump, and admissible windows narrower than the envelope's scan cell
    (0.25 m/s^2) are not seen (issue 11 replaces those fallbacks by the support polygon's edges)."""
    m = model("physical")
    states = [s for s in random_states(17, 40) if int(m.step(s).in_contact.sum()) >= 3]
    kinds = [check_against_bisection(m, s) for s in states]
    assert len(kinds) >= 20 and kinds.count("inside") >= 5


@pytest.mark.parametrize("convention", ["physical", "thesis"])
def test_envelope_equals_bisection_on_the_thesis_scenarios(convention: str) -> None:
    """Samples of Examples 1 (case 4 test 3, 5 m/s^2) and 2 (case 1 test 2) in both conventions
    (the thesis convention's two-leg case logic is discontinuous off these states)."""
    m = model(convention)
    for case, test in ((4, 3), (1, 2)):
        inp = scenario(case, test, 0.1).model_input()
        for i in range(0, len(inp), 4):
            check_against_bisection(m, inp.sample(i))


def test_support_change_inside_the_range() -> None:
    """A wheel known off the ground (contact hint) and a lateral acceleration: the range crosses
    contact changes (a wheel lifting before the margin reaches the level), and the bound still
    equals bisection."""
    m = model()
    base = static_input((60, -30, -45, 45))
    for ay in (-1.5, 0.0, 2.0):
        inp = replace(base, linear_acceleration=np.array([[0.5, ay, 0.0]]))
        check_against_bisection(m, inp)


def test_unknown_envelope_is_nan() -> None:
    env = unknown_envelope(LEVEL)
    assert all(math.isnan(v) for v in (env.ax_min, env.ax_max, env.ay_min, env.ay_max))
