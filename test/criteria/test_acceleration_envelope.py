"""The admissible acceleration envelope (criteria/acceleration_envelope.py) against bisection on the
model: for every state, along x and y, the first acceleration (from the measured one outwards)
where margin_min_per_weight reaches the level, found by a grid scan and bisection on
RoverModel.step alone, must equal the envelope's bound to 1e-6 m/s^2. Then the closed form's
premises and properties on the suite's seeded in-limit sampler (test_support_margins.random_input):
the load affine in the acceleration, every bound a bracketed crossing of the model's margin with
the range between admissible, the compiled kernel equal to the numpy formulation, the batch
equal to cycle by cycle, the heading from the output attitude, bad input."""
from __future__ import annotations

import functools
import math
import sys
from dataclasses import fields, replace

import numpy as np
import pytest
from conftest import TEST_DIR
from model_helpers import params, scenario, static_input

from rover_stability.criteria import acceleration_envelope as ae
from rover_stability.criteria.acceleration_envelope import (
    acceleration_envelope,
    cycle_envelope,
    envelope,
    heading_frame_input,
    measured_acceleration,
    unknown_envelope,
)
from rover_stability.model import support as sp
from rover_stability.model.attitude import heading, rotate_about_vertical
from rover_stability.model.dynamics import inertial_sign
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel

sys.path.insert(0, str(TEST_DIR / "model"))
from test_support_margins import random_input, valid_states  # noqa: E402  (the suite's in-limit sampler)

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
    acceleration (the range may reach lifted wheels and the onset of tipping)."""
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


def test_envelope_equals_bisection_on_the_suites_in_limit_states() -> None:
    """The suite's seeded sampler (joints within config/rover.yaml's limits, rough terrain,
    tilted platforms, random hints): states with at least three carrying wheels, inside and
    outside the level, against bisection on RoverModel.step."""
    m = model("physical")
    inp, out = valid_states(m, random_input(20261222, 60))
    picks = [i for i in range(len(inp)) if out.support_count[i] >= 3][:12]
    kinds = [check_against_bisection(m, inp.sample(i)) for i in picks]
    assert len(kinds) == 12 and "inside" in kinds


# --- the closed form's premises and properties on the suite's in-limit states ----------------------
@functools.cache
def in_limit_states(seed: int = 20261217, n: int = 600) -> tuple[ModelInput, ModelOutput]:
    """The suite's in-limit random states (test_support_margins.random_input), yaw random too
    (the envelope is in the heading frame), with their model outputs."""
    m = model("physical")
    raw = random_input(seed, n)
    raw.attitude[:, 2] = np.random.default_rng(seed + 1).uniform(-math.pi, math.pi, n)
    return valid_states(m, raw)


def along(inp: ModelInput, a: np.ndarray) -> ModelInput:
    """`inp` with the model-frame (heading-frame) platform accelerations a (n, 3): yaw 0 and the
    attitude's roll and pitch as the model computed them (heading_frame_input's frame)."""
    out = model("physical").evaluate(inp)
    att = np.column_stack([out.attitude[:, :2], np.zeros(len(inp))])
    def turned(v: np.ndarray | None) -> np.ndarray | None:
        return None if v is None else rotate_about_vertical(v, ae._heading(out.attitude))
    return replace(inp, attitude=att, linear_acceleration=a, angular_velocity=turned(inp.angular_velocity),
                   angular_acceleration=turned(inp.angular_acceleration))


def test_the_load_is_affine_in_the_acceleration() -> None:
    """The closed form's premise: changing the platform acceleration by d leaves the geometry, the
    support and the centre of mass as they are and changes the applied force by s_i m d, its
    moment by s_i m c x d, and every edge margin by the edge margin of that load (support.py's
    formula, an independent evaluation of the model)."""
    m = model("physical")
    inp, out = in_limit_states()
    base = along(inp, measured_acceleration(m, inp, out))
    out0 = m.evaluate(base)
    np.testing.assert_allclose(out0.edge_margin, out.edge_margin, atol=1e-9)     # the same state
    scale = inertial_sign("physical") * m.params.total_mass
    rng = np.random.default_rng(5)
    d = rng.normal(0.0, 3.0, (len(inp), 3))
    out1 = m.evaluate(replace(base, linear_acceleration=base.linear_acceleration + d))
    for name in ("contact_points", "surface_normals", "centre_of_mass", "support"):
        np.testing.assert_array_equal(getattr(out1, name), getattr(out0, name))
    np.testing.assert_allclose(out1.applied_force - out0.applied_force, scale * d, atol=1e-9)
    np.testing.assert_allclose(out1.applied_moment - out0.applied_moment,
                               scale * np.cross(out0.centre_of_mass, d), atol=1e-9)
    three = out0.support_count >= 3                            # two wheels: -|m|, not affine
    slope = sp.edge_margins(out0.contact_points, out0.surface_normals, scale * d,
                            scale * np.cross(out0.centre_of_mass, d), out0.support)
    np.testing.assert_allclose((out1.edge_margin - out0.edge_margin)[three], slope[three], atol=1e-9)


@pytest.mark.parametrize("draws", [pytest.param(600, id="600"),
                                   pytest.param(4000, id="4000", marks=pytest.mark.exhaustive)])
def test_bounds_are_bracketed_crossings_of_the_models_margin(draws: int) -> None:
    """On the in-limit states, one batch: the model's margin_min_per_weight is above the level
    1e-7 m/s^2 inside every finite bound and at or below it 1e-7 outside (edges and the onset of
    tipping alike), above it at 16 points across every range (clipped to the search limit: no
    admissibility gap the closed form missed; wheels unload inside many of the ranges), and at or
    below it along the whole axis (61 points) where the envelope says there is no admissible
    acceleration."""
    m = model("physical")
    inp, out = in_limit_states(20261217, draws)
    base = along(inp, measured_acceleration(m, inp, out))
    env = envelope(m, inp, out, LEVEL)
    np.testing.assert_allclose(env.measured, base.linear_acceleration)
    limit = ae.SEARCH_LIMIT
    rows, axes, accel, want, at_bound = [], [], [], [], []
    kinds = {"tipping": 0, "edge": 0, "none": 0, "inside": 0, "outside": 0}

    def probe(i: int, axis: int, value: float, admissible: bool, bound: bool = False) -> None:
        a = env.measured[i].copy()
        a[axis] = value
        rows.append(i)
        axes.append(axis)
        accel.append(a)
        want.append(admissible)
        at_bound.append(bound)

    for i in range(len(inp)):
        for axis, (lo, hi) in enumerate(((env.ax_min[i], env.ax_max[i]), (env.ay_min[i], env.ay_max[i]))):
            c = env.measured[i, axis]
            if math.isnan(lo):
                assert math.isnan(hi)
                kinds["none"] += 1
                for v in np.linspace(c - limit, c + limit, 61):
                    probe(i, axis, v, False)
                continue
            kinds["inside" if lo < c < hi else "outside"] += 1
            for bound, outward in ((lo, -1.0), (hi, 1.0)):
                if math.isfinite(bound):
                    probe(i, axis, bound - outward * 1e-7, True, True)
                    probe(i, axis, bound + outward * 1e-7, False, True)
            for v in np.linspace(max(lo, c - limit), min(hi, c + limit), 18)[1:-1]:
                probe(i, axis, v, True)
    idx = np.array(rows)
    probes = ModelInput(**{f.name: None if getattr(base, f.name) is None else getattr(base, f.name)[idx]
                           for f in fields(base)})
    got = m.evaluate(replace(probes, linear_acceleration=np.array(accel)))
    admissible = got.margin_min_per_weight - LEVEL > 0
    np.testing.assert_array_equal(admissible, np.array(want))
    # the kinds of bounds this draw exercises (outside each finite bound): an edge reaching the
    # level, the onset of tipping with every edge above it
    outer = ~np.array(want) & np.array(at_bound)
    edges_min = np.nanmin(np.where(np.isnan(got.edge_margin_per_weight), np.inf, got.edge_margin_per_weight), axis=1)
    kinds["tipping"] = int((outer & got.tipping & (edges_min > LEVEL)).sum())
    # ranges across which the minimum-norm forces change their support (a wheel unloading)
    inner = np.array(want)
    patterns: dict[tuple[int, int], set[bytes]] = {}
    for k in np.flatnonzero(inner).tolist():
        patterns.setdefault((rows[k], axes[k]), set()).add(got.in_contact[k].tobytes())
    kinds["unloading"] = sum(len(p) > 1 for p in patterns.values())
    kinds["edge"] = int((outer & (edges_min <= LEVEL)).sum())
    assert min(kinds.values()) >= 10, kinds


@pytest.mark.parametrize("accel", ["given", "wheels"])
def test_the_compiled_kernel_equals_the_numpy_formulation(accel: str) -> None:
    """model/envelope_kernel.py against _numpy_physical_envelope, the same states, with the
    platform acceleration given and from the wheels (linear_acceleration None)."""
    m = model("physical")
    assert m.backend == "numba"
    inp, _ = in_limit_states()
    if accel == "wheels":
        inp = replace(inp, linear_acceleration=None)
    out = m.evaluate(inp)
    got = ae._physical_envelope(m, inp, out, LEVEL, ae.SEARCH_LIMIT)
    want = ae._numpy_physical_envelope(m, inp, out, LEVEL, ae.SEARCH_LIMIT)
    for name in ("ax_min", "ax_max", "ay_min", "ay_max", "measured", "dmargin_dax", "dmargin_day"):
        np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=1e-12, atol=1e-12, err_msg=name)
    for name in ("ax_min_edge", "ax_max_edge", "ay_min_edge", "ay_max_edge", "min_edge"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


def test_the_batch_equals_cycle_by_cycle() -> None:
    """envelope over n cycles = acceleration_envelope of each (bit for bit), both conventions
    (the thesis convention on Example 1's samples)."""
    m = model("physical")
    inp, out = in_limit_states()
    batch = envelope(m, inp, out, LEVEL)
    for i in range(0, len(inp), 7):
        one = acceleration_envelope(m, inp.sample(i), LEVEL, out=out.sample(i))
        assert repr(one) == repr(batch.cycle(i)), i            # repr: NaN equals NaN, arrays compare
    t = model("thesis")
    series = scenario(4, 3, 0.1).model_input()
    sub = ModelInput(**{f.name: None if getattr(series, f.name) is None else getattr(series, f.name)[::8]
                        for f in fields(series)})
    batch = envelope(t, sub, t.evaluate(sub), LEVEL)
    for i in range(len(sub)):
        assert repr(acceleration_envelope(t, sub.sample(i), LEVEL)) == repr(batch.cycle(i)), i


def test_the_heading_comes_from_the_output_attitude() -> None:
    """measured_acceleration turns the given acceleration by the heading the model removed, read
    from its output attitude: equal to attitude.heading of R = Rx(roll) Ry(pitch) Rz(yaw) built
    here from the input attitude."""
    m = model("physical")
    inp, out = in_limit_states()
    r, p, y = inp.attitude.T
    zero, one = np.zeros_like(r), np.ones_like(r)
    rx = np.stack([one, zero, zero, zero, np.cos(r), -np.sin(r), zero, np.sin(r), np.cos(r)], -1).reshape(-1, 3, 3)
    ry = np.stack([np.cos(p), zero, np.sin(p), zero, one, zero, -np.sin(p), zero, np.cos(p)], -1).reshape(-1, 3, 3)
    rz = np.stack([np.cos(y), -np.sin(y), zero, np.sin(y), np.cos(y), zero, zero, zero, one], -1).reshape(-1, 3, 3)
    want = rotate_about_vertical(inp.linear_acceleration, heading(rx @ ry @ rz))
    np.testing.assert_allclose(measured_acceleration(m, inp, out), want, atol=1e-12)


def test_bad_input_gives_nan_never_a_bound() -> None:
    """A negative or NaN level gives NaN bounds (the closed form needs a level >= 0); a cycle whose
    acceleration is not finite gets NaN bounds and no edges (the others of the batch are
    unaffected); a cycle the model refuses gets unknown_envelope from cycle_envelope."""
    m = model("physical")
    inp, out = in_limit_states()
    for level in (-0.01, math.nan):
        refused = envelope(m, inp, out, level)
        assert np.isnan(refused.ax_min).all() and np.isnan(refused.ay_max).all()
        assert (refused.ax_max_edge == -1).all() and (refused.min_edge == -1).all()
    bad = inp.linear_acceleration.copy()
    bad[3] = np.nan
    env = envelope(m, replace(inp, linear_acceleration=bad), out, LEVEL)
    good = envelope(m, inp, out, LEVEL)
    assert math.isnan(env.ax_min[3]) and math.isnan(env.ay_max[3]) and env.ax_max_edge[3] == -1
    np.testing.assert_array_equal(np.delete(env.ax_max, 3), np.delete(good.ax_max, 3))
    # the thesis convention's walk calls the model: an input it refuses gives NaN, not a raise
    t = model("thesis")
    ok = static_input()
    refused = replace(ok, joint_position=np.full((1, 12), 1e12))
    got = cycle_envelope(t, refused, LEVEL, t.step(ok))
    assert all(math.isnan(v) for v in (got.ax_min, got.ax_max, got.ay_min, got.ay_max))
    assert (got.x.edge_lo, got.x.edge_hi, got.min_edge) == (-1, -1, -1)
    with pytest.raises(ValueError):
        acceleration_envelope(t, refused, LEVEL)


def test_a_default_pipeline_computes_the_envelope_every_known_cycle() -> None:
    """On by default (the node's parameters and config/stability_monitor.yaml): evaluate of Example
    1 gives every known cycle an envelope, the batch's arrays equal envelope() of its own model
    inputs and outputs, and Conf_0's forward bound is set by the rear edge; the thesis convention
    computes none (PipelineConfig.computes_envelope)."""
    from conftest import REPO_ROOT

    from rover_stability.pipeline.monitor_settings import node_settings
    from rover_stability.tools.evaluate import run_bag

    assert node_settings(None, {}).pipeline.computes_envelope
    assert not node_settings(None, {"convention": "thesis"}).pipeline.computes_envelope
    ev = run_bag(REPO_ROOT / "bags" / "thesis" / "case04_test3")
    batch = ev.batch
    assert batch is not None and batch.envelopes is not None
    env = batch.envelopes
    assert len(env) == len(batch.known) > 3000
    want = envelope(model("physical"), batch.model_input, batch.output, node_settings(None, {}).pipeline.levels.alarm)
    for name in ("ax_min", "ax_max", "ay_min", "ay_max", "measured", "dmargin_dax"):
        np.testing.assert_array_equal(getattr(env, name), getattr(want, name))
    assert np.isfinite(env.ax_max).mean() > 0.9
    cycles = [c for c in ev.cycles if c.output is not None]
    assert all(c.envelope is not None for c in cycles)
    assert {ae.edge_name(int(e)) for e in env.ax_max_edge[np.isfinite(env.ax_max)]} <= {"rear", "rf-lr", "rr-lf"}
