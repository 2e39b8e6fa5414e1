"""The known cycles' stages after the model in one compiled call (known_cycles.run_known -> known_kernel.known_rows)
give the bits of the stages called one by one (the oracle: known_cycles.model_stage, i.e.
model_stage.evaluate_with_contact_from_geometry and peer_criteria.model_criteria, then
level_policy.decide and acceleration_envelope.model_envelope_rows): every field of the model
output, the criteria, the policy's outputs and state, the envelope rows, the hints the model ran
on and the lifted wheels, on thesis scenarios and on the suite's seeded random in-limit states
(random grounds: lifted wheels re-run hinted NO_CONTACT), one cycle at a time and all at once
(serial and parallel model), in both conventions and with a peer criterion; and where the compiled
call gives up (a refused cycle) run_known raises the stages' error.
"""
from __future__ import annotations

import sys
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import TEST_DIR
from model_helpers import params, scenario

from rover_stability.model import kernel
from rover_stability.model.rover_model import InputError, ModelInput, RoverModel
from rover_stability.pipeline import known_cycles as kc
from rover_stability.pipeline.config import Criterion, PipelineConfig
from rover_stability.pipeline.level_policy import PolicyState, decide

sys.path.insert(0, str(TEST_DIR / "model"))
from test_support_margins import random_input, valid_states  # noqa: E402  (the suite's in-limit sampler)


def _equal(a: Any, b: Any, where: str) -> None:
    x, y = np.asarray(a), np.asarray(b)
    assert x.shape == y.shape and x.dtype == y.dtype, where
    assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), where


def stages(model: RoverModel, config: PipelineConfig, inp: ModelInput, t: np.ndarray, restart: np.ndarray,
           state: PolicyState) -> tuple[kc.KnownCycles, PolicyState]:
    """The oracle: the stages called one by one."""
    inp, out, lifted, peers = kc.model_stage(model, inp, config)
    policy, state = decide(t, out, peers, restart, state, config)
    envelopes = (kc.model_envelope_rows(model, inp, out, config.levels.alarm) if config.computes_envelope
                 else None)
    return kc.KnownCycles(inp, out, lifted, peers, policy, envelopes), state


def assert_same(got: kc.KnownCycles, want: kc.KnownCycles) -> None:
    for f in fields(want.output):
        _equal(getattr(got.output, f.name), getattr(want.output, f.name), f"output.{f.name}")
    for f in fields(want.criteria):
        _equal(getattr(got.criteria, f.name), getattr(want.criteria, f.name), f"criteria.{f.name}")
    for f in fields(want.model_input):
        if getattr(want.model_input, f.name) is None:
            assert getattr(got.model_input, f.name) is None, f.name
        else:
            _equal(getattr(got.model_input, f.name), getattr(want.model_input, f.name), f"input.{f.name}")
    assert got.lifted == want.lifted
    for name in ("ints", "flags", "reals"):
        _equal(getattr(got.policy, name), getattr(want.policy, name), f"policy.{name}")
    if want.envelopes is None:
        assert got.envelopes is None
    else:
        assert got.envelopes is not None
        _equal(got.envelopes.values, want.envelopes.values, "envelope values")
        _equal(got.envelopes.edges, want.envelopes.edges, "envelope edges")


def assert_compiled_equals_stages(model: RoverModel, config: PipelineConfig, inp: ModelInput, *,
                                  one_at_a_time: bool = True) -> kc.KnownCycles:
    """run_known's compiled call (it must not give up here) == the stages, all cycles at once and
    (optionally) cycle by cycle with the policy's state carried; the states equal too."""
    k = len(inp)
    t = np.arange(k, dtype=np.int64) * 10_000_000
    restart = np.zeros(k, bool)
    restart[::7] = True
    s1, s2 = PolicyState(), PolicyState()
    got = kc._compiled_known(model, config, inp, t, restart, s1)
    assert got is not None
    want, s2 = stages(model, config, inp, t, restart, s2)
    assert_same(got, want)
    for name in ("ints", "reals"):
        _equal(getattr(s1, name), getattr(s2, name), name)
    _equal(s1.window_t, s2.window_t, "window")
    if one_at_a_time:
        state = PolicyState()
        for i in range(k):
            one, state = kc.run_known(model, config, inp.sample(i), t[i:i + 1], restart[i:i + 1], state)
            assert one.lifted == [got.lifted[i]]
            _equal(one.output.margin_min, got.output.margin_min[i:i + 1], "margin_min")
            _equal(one.output.edge_margin, got.output.edge_margin[i:i + 1], "edge_margin")
            _equal(one.criteria.force_angle, got.criteria.force_angle[i:i + 1], "force_angle")
            _equal(one.policy.reals, got.policy.reals[:, i:i + 1], "policy")
            if got.envelopes is not None:
                assert one.envelopes is not None
                _equal(one.envelopes.values, got.envelopes.values[i:i + 1], "envelope")
    return got


@pytest.fixture(scope="module")
def random_states() -> ModelInput:
    """The suite's seeded random in-limit states the model accepts (random grounds, hints,
    attitudes, accelerations)."""
    model = RoverModel(params(), "physical")
    inp, _ = valid_states(model, random_input(11, 260))
    return inp


@pytest.mark.parametrize("convention", ["physical", "thesis"])
def test_random_states_equal_the_stages(random_states: ModelInput, convention: str) -> None:
    model = RoverModel(params(), convention)
    got = assert_compiled_equals_stages(model, PipelineConfig(convention=convention), _rows(random_states, 60))
    assert any(got.lifted)                          # lifted wheels re-run hinted NO_CONTACT occur
    assert (got.envelopes is not None) == (convention == "physical")


def test_a_peer_criterion_and_the_force_angle(random_states: ModelInput) -> None:
    model = RoverModel(params(), "physical")
    for criterion in (Criterion.DYNAMIC_MARGIN, Criterion.FORCE_ANGLE):
        assert_compiled_equals_stages(model, PipelineConfig(criterion=criterion), _rows(random_states, 40),
                                      one_at_a_time=False)


def test_the_parallel_model_gives_the_same_bits(random_states: ModelInput) -> None:
    """From kernel.PARALLEL_MIN_SAMPLES cycles the model runs on numba's threads, the rest in the
    compiled call: the same bits as the stages (whose evaluate runs the parallel kernel too)."""
    model = RoverModel(params(), "physical")
    n = kernel.PARALLEL_MIN_SAMPLES
    reps = -(-n // len(random_states))
    many = ModelInput(**{f.name: (None if getattr(random_states, f.name) is None else
                                  np.concatenate([getattr(random_states, f.name)] * reps)[:n])
                         for f in fields(random_states)})
    assert_compiled_equals_stages(model, PipelineConfig(), many, one_at_a_time=False)


@pytest.mark.parametrize("case,test", [(1, 1), (4, 3)])
def test_thesis_scenarios_equal_the_stages(case: int, test: int) -> None:
    inp = scenario(case, test, 2.0).model_input()
    assert len(inp) > 400
    assert_compiled_equals_stages(RoverModel(params(), "physical"), PipelineConfig(), _rows(inp, 100, len(inp) // 100))


def test_the_kinematic_attitude_re_runs_with_the_lifted_hints() -> None:
    """A lifted wheel under the kinematic attitude (which depends on the hints: recomputed for the
    re-run, as RoverModel.step does): the compiled path equals the stages."""
    flat = scenario(1, 1, 2.0).model_input().sample(0)
    low = flat.ground_height.copy()
    low[0, 0] -= 0.05                     # RF's ground 5 cm down: the rover rocks, a wheel lifts
    got = assert_compiled_equals_stages(RoverModel(params(), "physical"), PipelineConfig(),
                                        replace(flat, attitude=None, ground_height=low))
    assert got.lifted[0]
    wheels = ["RF", "RR", "LF", "LR"]
    assert all(got.model_input.contact_hint[0, wheels.index(w)] == 2 for w in got.lifted[0])


def test_a_refused_cycle_raises_the_models_error_and_leaves_the_policy() -> None:
    model = RoverModel(params(), "physical")
    config = PipelineConfig()
    t, restart = np.zeros(1, np.int64), np.zeros(1, bool)
    refused = replace(scenario(1, 1, 2.0).model_input().sample(0), joint_velocity=np.full((1, 12), np.nan))
    state = PolicyState()
    before = state.ints.copy()
    assert kc._compiled_known(model, config, refused, t, restart, state) is None
    with pytest.raises(InputError, match="non-finite"):
        kc.run_known(model, config, refused, t, restart, state)
    _equal(state.ints, before, "the policy's state untouched")


def test_the_kernel_is_registered_with_the_cache_warm_up() -> None:
    from rover_stability.model import kernel_cache
    from rover_stability.pipeline import known_kernel

    assert ("pipeline", "known_kernel") in kernel_cache._COMPILED_ELSEWHERE
    assert "rover_stability.pipeline.known_cycles" in kernel_cache._WARM_UPS
    assert Path(known_kernel.__file__).with_suffix("") == (Path(kernel_cache.__file__).parents[1]
                                                            / "pipeline" / "known_kernel")


def _rows(inp: ModelInput, n: int, step: int = 1) -> ModelInput:
    """n samples of `inp`, every step-th (strided views: the model takes them as they are)."""
    return ModelInput(**{f.name: (None if getattr(inp, f.name) is None else getattr(inp, f.name)[::step][:n])
                         for f in fields(inp)})
