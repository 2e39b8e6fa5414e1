"""The compiled peer criteria (criteria/criteria_kernel.py, behind peer_criteria.criteria,
edge_wheels and hull_wheels) against their numpy formulation (criteria/reference/
peer_criteria_numpy.py, the test oracle), and n cycles in one call against one at a time.

Tolerance against the oracle: none. The kernel performs the oracle's operations in the oracle's
order (elementwise IEEE arithmetic, sums of three left to right, numpy's cross-product formula,
libm's atan2 on both sides), so every value is compared exactly, with its sign (NaN where the
oracle has NaN). n at once against one at a time: the same bits, NaN payloads included (each
row is computed on its own).

Cases: the hand-computed boxes of test_criteria (inclines, accelerations, couples, every support
set of four, three, two, one and no wheel), the thesis scenarios with their hints and random
support sets, and the suite's seeded in-limit sampler (test_support_margins.random_input) in both
dynamics conventions.
"""
from __future__ import annotations

import functools
import itertools
import math
import sys
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import TEST_DIR
from model_helpers import params, run
from test_criteria import box, rot_x, rot_y, stack

from rover_stability.criteria import peer_criteria as crit
from rover_stability.criteria.reference import peer_criteria_numpy as ref
from rover_stability.model import support as sp
from rover_stability.model.rover_model import ModelOutput, RoverModel

sys.path.insert(0, str(TEST_DIR / "model"))
from test_support_margins import random_input, valid_states  # noqa: E402  (the suite's in-limit sampler)

FIELDS = tuple(f.name for f in fields(crit.CriteriaOutput))
#: Every support set of four wheels (16 rows).
ALL_SETS = np.array(list(itertools.product([False, True], repeat=4)))


@dataclass
class Rows:
    """A CriteriaInput with surface normals (a slice of a ModelOutput's fields)."""

    contact_points: np.ndarray
    surface_normals: np.ndarray
    centre_of_mass: np.ndarray
    applied_force: np.ndarray
    applied_moment: np.ndarray
    weight: float


def rows(out: Any, sl: slice) -> Rows:
    return Rows(out.contact_points[sl], out.surface_normals[sl], out.centre_of_mass[sl], out.applied_force[sl],
                out.applied_moment[sl], out.weight)


@functools.cache
def in_limit_states(convention: str) -> tuple[np.ndarray, ModelOutput]:
    """The suite's in-limit random states: their hints and model outputs."""
    inp, out = valid_states(RoverModel(params(), convention), random_input(20261223, 800))
    return inp.contact_hint, out


def assert_equals_oracle(out: Any, support: np.ndarray | None) -> crit.CriteriaOutput:
    got, want = crit.criteria(out, support), ref.criteria(out, support)
    for name in FIELDS:
        a, b = getattr(got, name), getattr(want, name)
        assert a.shape == b.shape and a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, err_msg=name)                 # NaN where NaN
        if a.dtype.kind == "f":
            known = ~np.isnan(a)
            np.testing.assert_array_equal(np.signbit(a[known]), np.signbit(b[known]), err_msg=name)
    return got


def assert_rows_alone_give_the_same_bits(out: Any, support: np.ndarray) -> None:
    together = crit.criteria(out, support)
    for i in range(len(support)):
        alone = crit.criteria(rows(out, slice(i, i + 1)), support[i:i + 1])
        for name in FIELDS:
            a, b = getattr(together, name)[i:i + 1], getattr(alone, name)
            assert a.shape == b.shape and a.dtype == b.dtype, name
            if a.dtype.kind == "f":
                a, b = a.view(np.uint64), b.view(np.uint64)
            np.testing.assert_array_equal(a, b, err_msg=f"{name} at row {i}")


def random_boxes(n: int, seed: int) -> Any:
    """Tilted, accelerated boxes with couples (test_criteria's random loads), vertical normals."""
    rng = np.random.default_rng(seed)
    samples = []
    for _ in range(n):
        R = rot_x(rng.uniform(-0.6, 0.6)) @ rot_y(rng.uniform(-0.6, 0.6))
        samples.append(box(R, a=rng.uniform(0.1, 0.5), b=rng.uniform(0.1, 0.4), h=rng.uniform(0.05, 0.5),
                           accel=rng.normal(0, 4, 3), couple=rng.normal(0, 3, 3)))
    b = stack(samples)
    return Rows(b.contact_points, np.broadcast_to([0.0, 0.0, 1.0], b.contact_points.shape).copy(),
                b.centre_of_mass, b.applied_force, b.applied_moment, b.weight)


# ----------------------------------------------------------------------------- against the oracle

def test_boxes_equal_the_oracle_on_every_support_set() -> None:
    b = random_boxes(160, 11)
    support = ALL_SETS[np.arange(160) % 16]
    got = assert_equals_oracle(b, support)
    assert np.isnan(got.static_margin_min[support.sum(axis=1) < 2]).all()
    assert np.isfinite(got.static_margin_min[support.sum(axis=1) >= 2]).all()
    assert_equals_oracle(b, None)


def test_hand_computed_boxes_equal_the_oracle() -> None:
    """The boxes whose criteria test_criteria computes by hand: inclines up to past the tipping
    angle, a forward acceleration, a pure couple (the stand-in without surface normals)."""
    tip = math.atan(0.2 / 0.25)
    cases = ([box(rot_x(a)) for a in (0.0, 0.3, tip - 1e-6, tip, tip + 1e-6, 0.9)]
             + [box(rot_y(a)) for a in (0.4, math.atan(0.3 / 0.25))]
             + [box(np.eye(3), accel=np.array([ax, 0.0, 0.0])) for ax in (0.0, 2.0, 9.81 * 0.3 / 0.25, 15.0)]
             + [box(np.eye(3), couple=np.array([0.0, -t, 0.0])) for t in (0.0, 10.0, 29.43, 40.0)])
    assert_equals_oracle(stack(cases), None)
    for three in ([True, True, True, False], [False, True, False, True], [True, False, False, False]):
        assert_equals_oracle(box(np.eye(3)), np.array([three]))


@pytest.mark.parametrize("convention", ["physical", "thesis"])
@pytest.mark.parametrize("case,test", [(1, 1), (4, 3), (5, 1), (9, 1)])
def test_thesis_scenarios_equal_the_oracle(case: int, test: int, convention: str) -> None:
    s, out = run(case, test, convention, 2.0)
    support = crit.support_from_hint(s.contact_hint)
    assert_equals_oracle(out, support)
    mixed = support.copy()
    mixed[::3] = np.random.default_rng(case * 10 + test).random((len(mixed[::3]), 4)) < 0.7
    assert_equals_oracle(out, mixed)


@pytest.mark.parametrize("convention", ["physical", "thesis"])
def test_random_in_limit_states_equal_the_oracle(convention: str) -> None:
    hint, out = in_limit_states(convention)
    assert len(out) > 300
    assert_equals_oracle(out, crit.support_from_hint(hint))
    assert_equals_oracle(out, None)
    assert_equals_oracle(out, np.random.default_rng(5).random((len(out), 4)) < 0.6)


# ----------------------------------------------------------------------------- n at once == one at a time

@pytest.mark.parametrize("convention", ["physical", "thesis"])
def test_n_rows_at_once_equal_each_row_alone(convention: str) -> None:
    hint, out = in_limit_states(convention)
    support = crit.support_from_hint(hint)
    support[::5] = ALL_SETS[np.arange(len(support[::5])) % 16]          # every set, NaN rows among them
    assert_rows_alone_give_the_same_bits(out, support)


def test_n_rows_at_once_equal_each_row_alone_on_a_scenario() -> None:
    s, out = run(4, 3, "physical", 2.0)
    assert_rows_alone_give_the_same_bits(out, crit.support_from_hint(s.contact_hint))


# ----------------------------------------------------------------------------- the polygon

@pytest.mark.parametrize("convention", ["physical", "thesis"])
def test_the_polygon_is_the_models(convention: str) -> None:
    """hull_wheels: the model's numpy hull (support.hull_wheels) on any support set, and for the
    model's own support the vertices of its edge_margin's edges (one polygon)."""
    hint, out = in_limit_states(convention)
    support = crit.support_from_hint(hint)
    own = ~np.isnan(out.edge_margin)
    from_margins = np.zeros_like(support)
    for k, (a, b) in enumerate(sp.PAIRS.tolist()):
        from_margins[:, a] |= own[:, k]
        from_margins[:, b] |= own[:, k]
    np.testing.assert_array_equal(crit.hull_wheels(out, support), from_margins)
    np.testing.assert_array_equal(crit.hull_wheels(out, support), ref.hull_wheels(out, support))
    other = np.random.default_rng(8).random(support.shape) < 0.6
    np.testing.assert_array_equal(crit.hull_wheels(out, other),
                                  sp.hull_wheels(out.contact_points, out.surface_normals, other))
    assert (crit.hull_wheels(out, support) != support).any()              # wheels inside the hull occur


def test_edge_wheels_equal_the_oracle_on_every_support_set() -> None:
    np.testing.assert_array_equal(crit.edge_wheels(ALL_SETS), ref.edge_wheels(ALL_SETS))
    assert crit.edge_wheels(ALL_SETS).dtype == np.int64


def test_the_kernel_is_registered_with_the_cache_warm_up() -> None:
    """make setup's kernel_cache --fresh removes this module's cached code with the model's and
    warms it (criteria_kernel.warm), so no node or test compiles it on its first cycle."""
    from rover_stability.criteria import criteria_kernel
    from rover_stability.model import kernel_cache

    assert ("criteria", "criteria_kernel") in kernel_cache._COMPILED_ELSEWHERE
    assert "rover_stability.criteria.criteria_kernel" in kernel_cache._WARM_UPS
    assert Path(criteria_kernel.__file__).with_suffix("") == (Path(kernel_cache.__file__).parents[1]
                                                               / "criteria" / "criteria_kernel")
    criteria_kernel.warm()
