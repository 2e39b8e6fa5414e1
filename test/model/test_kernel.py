"""The compiled kernel (kernel.py, backend "numba") against the numpy path (backend "numpy").

Both conventions: every thesis scenario's samples and random states (lost contact, tipping and
edge fallbacks, turning rovers, kinematic attitude); the same errors; backend selection and the
environment kill switch. The parallel kernel (fastpath.evaluate_rows_parallel) against the serial
one: bit for bit; `step` never starts numba's threads. No timing here (rover_stability.tools.bench
measures it).
"""
from __future__ import annotations

import functools
from dataclasses import fields, replace

import numba  # noqa: F401,E402 - pinned (requirements/lock.txt): a broken install must fail here, not skip
import numpy as np
import pytest
from model_helpers import params, scenario, static_input

from rover_stability.model import kernel as fastpath
from rover_stability.model.contact import CASE_FOUR_GENERAL, CASE_FOUR_SYMMETRIC
from rover_stability.model.rover_model import FASTPATH_ENV, InputError, ModelInput, ModelOutput, RoverModel
from rover_stability.model.rover_parameters import continuous_joint_limits
from rover_stability.scenarios.thesis_scenarios import list_scenarios

CONVENTIONS = ("physical", "thesis")
#: Fields in metres or radians (compared with an absolute 1e-12); the others are forces and
#: moments (compared with 1e-12 of the weight) or exact (flags, codes).
_GEOMETRY = {"attitude", "contact_points", "surface_normals", "centre_of_mass", "margin_per_weight",
             "margin_min_per_weight"}
_EXACT = {"in_contact", "contact_case", "min_edge", "support", "edge_count", "support_count", "margin_min_edge",
          "tipping"}


@functools.cache
def model(convention: str, backend: str) -> RoverModel:
    m = RoverModel(params(), convention, backend=backend)
    assert m.backend == backend
    return m


def assert_same(out: ModelOutput, ref: ModelOutput, what: str = "") -> None:
    """All fields agree: dtypes and shapes, flags and codes exactly, numbers to 1e-12 (of the weight)."""
    assert out.weight == ref.weight and out.convention == ref.convention
    for f in fields(ModelOutput):
        if f.name in ("weight", "convention"):
            continue
        a, b = getattr(out, f.name), getattr(ref, f.name)
        assert a.dtype == b.dtype and a.shape == b.shape, (what, f.name, a.dtype, b.dtype, a.shape, b.shape)
        assert a.flags.c_contiguous, (what, f.name)
        if f.name in _EXACT:
            np.testing.assert_array_equal(a, b, err_msg=f"{what} {f.name}")
        else:
            atol = 1e-12 if f.name in _GEOMETRY else 1e-12 * ref.weight
            np.testing.assert_allclose(a, b, rtol=0, atol=atol, err_msg=f"{what} {f.name}")


def evaluate_kernel(m: RoverModel, inp: ModelInput) -> ModelOutput:
    """The kernel's result (not the numpy fallback): fails if any sample needed the fallback."""
    out = m._evaluate_kernel(inp.validated())
    assert out is not None, "the kernel handed the input to the numpy path"
    return out


#: Every SCENARIO_STRIDE-th sample of each thesis scenario at 20 Hz (1 001 of its 4 001): the
#: scenarios are smooth in time, so the stride keeps every contact case and support they reach
#: (test_scenario_batch_covers_the_scenarios) at a quarter of the numpy path's cost.
SCENARIO_STRIDE = 4


@functools.cache
def scenario_batch() -> tuple[ModelInput, tuple[str, ...]]:
    """Every thesis scenario (every SCENARIO_STRIDE-th sample at 20 Hz) in one input, and the
    scenario name of each sample (for the failure messages)."""
    parts, names = [], []
    for spec in list_scenarios():
        inp = scenario(spec.case, spec.test, 20.0).model_input()
        idx = np.arange(0, len(inp), SCENARIO_STRIDE)
        parts.append(ModelInput(**{f.name: None if getattr(inp, f.name) is None else getattr(inp, f.name)[idx]
                                   for f in fields(inp)}))
        names += [f"case{spec.case}_test{spec.test}"] * len(idx)
    return ModelInput.concatenate(parts), tuple(names)


def _where(a: np.ndarray, b: np.ndarray, atol: float, names: tuple[str, ...]) -> str:
    """The scenarios of the samples where a and b differ by more than atol (failure messages)."""
    bad = ~np.isclose(a, b, rtol=0, atol=atol, equal_nan=True)
    return ", ".join(sorted({names[i] for i in np.unique(np.nonzero(bad)[0])}))


def test_scenario_batch_covers_the_scenarios() -> None:
    """The strided batch still holds every contact case and support size of the full scenarios."""
    inp, _ = scenario_batch()
    assert len(inp) >= fastpath.PARALLEL_MIN_SAMPLES
    m = model("physical", "numba")
    full = ModelInput.concatenate([scenario(s.case, s.test, 20.0).model_input() for s in list_scenarios()])
    whole, strided = m.evaluate(full), m.evaluate(inp)
    assert set(strided.contact_case.tolist()) == set(whole.contact_case.tolist())
    assert set(strided.support_count.tolist()) == set(whole.support_count.tolist())


@pytest.mark.parametrize("attitude", ["imu", "kinematic"])
@pytest.mark.parametrize("convention", CONVENTIONS)
def test_scenarios_agree(convention: str, attitude: str) -> None:
    """Kernel == numpy path on every thesis scenario, with the IMU attitude and with the kinematic
    one (attitude and rates left to the model)."""
    inp, names = scenario_batch()
    if attitude == "kinematic":
        inp = replace(inp, attitude=None, angular_velocity=None, angular_acceleration=None)
    ref = model(convention, "numpy").evaluate(inp)
    kernel = evaluate_kernel(model(convention, "numba"), inp)
    atol = 1e-12 * ref.weight
    for f in ("normal_force", "margin", "joint_torques"):
        a, b = getattr(kernel, f), getattr(ref, f)
        assert a.shape == b.shape and np.allclose(a, b, rtol=0, atol=atol, equal_nan=True), \
            f"{f} differs in {_where(a, b, atol, names)}"
    assert_same(kernel, ref, f"{convention} {attitude}")
    if attitude == "imu":
        assert_same(model(convention, "numba").evaluate(inp), ref)


def random_states(seed: int, n: int) -> list[ModelInput]:
    """n one-sample states around the thesis configurations that the numpy path accepts: rough
    terrain, contact hints (some wheels known off the ground), tilted and turning platforms,
    large accelerations (tipping: the edge and single-wheel fallbacks)."""
    rng = np.random.default_rng(seed)
    base = scenario(1, 1, 20.0).model_input()
    m = model("physical", "numpy")
    keep: list[ModelInput] = []
    while len(keep) < n:
        i = int(rng.integers(len(base)))
        q = base.joint_position[i:i + 1] + rng.normal(0, 0.15, (1, 12))
        hint = rng.choice(np.array([0, 1, 2], np.uint8), size=(1, 4), p=[0.5, 0.3, 0.2])
        big = rng.random() < 0.3
        s = ModelInput(
            joint_position=q,
            joint_velocity=rng.normal(0, 1.0, (1, 12)),
            joint_acceleration=rng.normal(0, 2.0, (1, 12)),
            ground_height=rng.normal(0, 0.05, (1, 4)),
            slope_longitudinal=rng.normal(0, 0.15, (1, 4)),
            slope_lateral=rng.normal(0, 0.15, (1, 4)),
            contact_hint=hint,
            attitude=np.array(
                [[rng.normal(0, 0.2), rng.normal(0, 0.2), rng.uniform(-3, 3) if rng.random() < 0.5 else 0.0]]
            ),
            angular_velocity=rng.normal(0, 1.0, (1, 3)),
            angular_acceleration=rng.normal(0, 3.0, (1, 3)),
            linear_acceleration=rng.normal(0, 15.0 if big else 2.0, (1, 3)),
        )
        if rng.random() < 0.2:
            s = replace(s, attitude=None)
        if rng.random() < 0.2:
            s = replace(s, linear_acceleration=None, angular_velocity=None)
        try:
            m.step(s)
        except ValueError:
            continue
        keep.append(s)
    return keep


@functools.cache
def random_batches() -> list[ModelInput]:
    """Random states grouped by which optional fields they have (kinematic attitude or not, ...)."""
    groups: dict[tuple[bool, ...], list[ModelInput]] = {}
    for s in random_states(11, 600):
        groups.setdefault(tuple(getattr(s, f.name) is None for f in fields(s)), []).append(s)
    return [ModelInput.concatenate(g) for g in groups.values()]


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_random_states_agree(convention: str) -> None:
    cases: set[int] = set()
    lost = 0
    for inp in random_batches():
        ref = model(convention, "numpy").evaluate(inp)
        assert_same(evaluate_kernel(model(convention, "numba"), inp), ref, convention)
        cases |= set(ref.contact_case.tolist())
        lost += int((~ref.in_contact).any(axis=1).sum())
    # the states reach beyond four wheels on the ground (lost contact, tipping fallbacks)
    assert len(cases - {CASE_FOUR_GENERAL, CASE_FOUR_SYMMETRIC}) >= 2 and lost > 50


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_step_equals_evaluate_and_numpy(convention: str) -> None:
    inp = random_batches()[0]
    fast = model(convention, "numba")
    whole = fast.evaluate(inp)
    for i in range(0, len(inp), 7):
        one = fast.step(inp.sample(i))
        assert_same(one, whole.sample(i), f"sample {i}")
        assert_same(one, model(convention, "numpy").step(inp.sample(i)), f"sample {i}")


def test_results_do_not_depend_on_the_block() -> None:
    inp = scenario(3, 2, 100.0).model_input()
    m = model("physical", "numba")
    whole = m.evaluate(inp)
    part = m.evaluate(
        ModelInput(
            **{f.name: (None if getattr(inp, f.name) is None else getattr(inp, f.name)[1000:1300]) for f in fields(inp)}
        )
    )
    for f in fields(ModelOutput):
        if f.name not in ("weight", "convention"):
            np.testing.assert_array_equal(getattr(part, f.name), getattr(whole, f.name)[1000:1300])


def _kernel_args(m: RoverModel, inp: ModelInput) -> tuple:
    """The arguments of fastpath.evaluate_rows for a (validated, C-contiguous) input, as
    RoverModel._evaluate_kernel passes them (kinematic attitude computed by the model)."""
    calls: list[tuple] = []
    serial = fastpath.evaluate_rows

    def record(*args):
        calls.append(args)
        return serial(*args)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(fastpath, "evaluate_rows", record)
        mp.setattr(fastpath, "evaluate_rows_parallel", record)
        m._evaluate_kernel(inp.validated())
    return calls[0]


def assert_parallel_identical(m: RoverModel, inp: ModelInput, what: str) -> None:
    """The parallel kernel gives the serial kernel's outputs exactly (also with other chunk
    counts than the threads'), and so does RoverModel with and without it."""
    args = _kernel_args(m, inp)
    serial = fastpath.evaluate_rows(*args)
    assert not serial[3].any(), what
    for got in (
        fastpath.evaluate_rows_parallel(*args),
        fastpath._rows_parallel(*args, 1),
        fastpath._rows_parallel(*args, 3),
        # more chunks than samples on the small inputs (each chunk allocates its workspace)
        fastpath._rows_parallel(*args, len(inp) + 5 if len(inp) < 1000 else 61),
    ):
        for a, b in zip(got, serial):
            assert a.dtype == b.dtype and a.shape == b.shape, what
            np.testing.assert_array_equal(a, b, err_msg=what)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(fastpath, "PARALLEL_MIN_SAMPLES", 1)
        par = m._evaluate_kernel(inp.validated())
    ser = m._evaluate_kernel(inp.validated(), parallel=False)
    for f in fields(ModelOutput):
        np.testing.assert_array_equal(getattr(par, f.name), getattr(ser, f.name), err_msg=f"{what} {f.name}")


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_parallel_kernel_is_bit_identical_on_scenarios(convention: str) -> None:
    """Bit identity is about the chunking, not the physics: a quarter of the scenario batch
    (every 16th sample of each scenario, ~7 500 samples) is plenty."""
    full, _ = scenario_batch()
    inp = ModelInput(**{f.name: None if getattr(full, f.name) is None else getattr(full, f.name)[::4].copy()
                        for f in fields(full)})
    assert len(inp) >= fastpath.PARALLEL_MIN_SAMPLES  # evaluate runs the parallel kernel here
    m = model(convention, "numba")
    assert_parallel_identical(m, inp, f"{convention} scenarios")
    kin = replace(inp, attitude=None, angular_velocity=None, angular_acceleration=None)
    assert_parallel_identical(m, kin, f"{convention} scenarios kinematic")


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_parallel_kernel_is_bit_identical_on_random_states(convention: str) -> None:
    for k, inp in enumerate(random_batches()):
        assert_parallel_identical(model(convention, "numba"), inp, f"{convention} batch {k}")


_STEP_ONLY = """
import numba
from rover_stability.model import kernel as fastpath
from rover_stability.model.rover_model import RoverModel
from rover_stability.model.rover_parameters import load_params
from rover_stability.scenarios.thesis_scenarios import generate, get_scenario
from dataclasses import replace


def omp_mapped():
    with open("/proc/self/maps") as maps:
        return sorted({line.split()[-1] for line in maps
                       if any(k in line for k in ("libgomp", "libomp", "libiomp", "libtbb", "omppool",
                                                  "tbbpool", "workqueue"))})


def layer():
    try:
        return numba.threading_layer()
    except ValueError:
        return None


p = load_params()
inp = generate(get_scenario(1, 1), p, 20.0).model_input()
for convention in ("physical", "thesis"):
    m = RoverModel(p, convention)
    for i in range(0, len(inp), 97):
        m.step(inp.sample(i))
        m.step(replace(inp.sample(i), attitude=None))
    m.evaluate(inp.sample(0))
print("steps", layer(), omp_mapped(), len(fastpath._chunks_parallel.overloads))
m.evaluate(inp)
print("evaluate", layer(), bool(omp_mapped()), len(fastpath._chunks_parallel.overloads))
"""


def test_step_never_starts_threads(run_python) -> None:
    # a process that only steps (the node) loads no threading layer and compiles no parallel
    # kernel; a long evaluate then does (the check sees it)
    lines = run_python(_STEP_ONLY).stdout.splitlines()
    assert lines[0] == "steps None [] 0", lines
    assert lines[1].startswith("evaluate ") and lines[1].endswith(" True 1") and "None" not in lines[1], lines


def _errors(call) -> tuple[type, str]:
    with pytest.raises(ValueError) as info:
        call()
    return type(info.value), str(info.value)


@pytest.mark.parametrize("convention", CONVENTIONS)
@pytest.mark.parametrize("name", ["joint_position", "slope_lateral", "attitude", "linear_acceleration"])
def test_non_finite_inputs_raise_the_same_error(convention: str, name: str) -> None:
    inp = scenario(2, 1, 20.0).model_input()
    arr = np.array(getattr(inp, name))
    arr[5, 1] = np.nan
    bad = replace(inp, **{name: arr})
    ref = _errors(lambda: model(convention, "numpy").evaluate(bad))
    assert ref[0] is InputError and name in ref[1]
    assert _errors(lambda: model(convention, "numba").evaluate(bad)) == ref
    assert _errors(lambda: model(convention, "numba").step(bad.sample(5))) == _errors(
        lambda: model(convention, "numpy").step(bad.sample(5))
    )


@pytest.mark.parametrize("convention", CONVENTIONS)
@pytest.mark.parametrize("shoulders", [(0, 0, 0, 0), (-45, 45, 45, -45)])
def test_degenerate_geometry_raises_the_same_error(convention: str, shoulders) -> None:
    """Both backends refuse the same samples with the same message: these joint sets are outside
    the joint limits (InputError first); without limits the geometry check (ContactError)."""
    bad = static_input(shoulders)
    limited = _errors(lambda: model(convention, "numpy").evaluate(bad))
    assert limited[0] is InputError and "outside" in limited[1]
    assert _errors(lambda: model(convention, "numba").evaluate(bad)) == limited
    assert _errors(lambda: model(convention, "numba").step(bad)) == limited
    ref = _errors(lambda: free_model(convention, "numpy").evaluate(bad))
    assert "degenerate" in ref[1]
    assert _errors(lambda: free_model(convention, "numba").evaluate(bad)) == ref
    assert _errors(lambda: free_model(convention, "numba").step(bad)) == ref
    # one bad sample in a long input: the message of the numpy path's pass over all samples
    good = static_input(n=3000)
    q = good.joint_position.copy()
    q[2500] = bad.joint_position[0]
    long = replace(good, joint_position=q)
    for make in (model, free_model):
        fast, ref_model = make(convention, "numba"), make(convention, "numpy")
        assert _errors(lambda: fast.evaluate(long)) == _errors(lambda: ref_model.evaluate(long))  # noqa: B023


@functools.cache
def free_model(convention: str, backend: str) -> RoverModel:
    """`model` without joint limits (every joint continuous)."""
    return RoverModel(replace(params(), joint_limits=continuous_joint_limits()), convention, backend)


def test_hint_out_of_range_in_step() -> None:
    bad = replace(static_input(), contact_hint=np.full((1, 4), 3, np.uint8))
    assert _errors(lambda: model("physical", "numba").step(bad)) == _errors(
        lambda: model("physical", "numpy").step(bad)
    )


def test_backend_selection() -> None:
    assert RoverModel(params()).backend == "numba"
    assert RoverModel(params(), backend="numpy").backend == "numpy"
    assert RoverModel(params(), backend="numba").backend == "numba"
    with pytest.raises(ValueError, match="backend"):
        RoverModel(params(), backend="fortran")


_SHOW_BACKENDS = """
from rover_stability.model.rover_model import RoverModel
from rover_stability.model.rover_parameters import load_params
p = load_params()
print(RoverModel(p).backend, RoverModel(p, backend="numba").backend, RoverModel(p, backend="numpy").backend)
"""


@pytest.mark.parametrize("value,auto", [("0", "numpy"), ("1", "numba")])
def test_environment_kill_switch(run_python, value: str, auto: str) -> None:
    result = run_python(_SHOW_BACKENDS, env={FASTPATH_ENV: value})
    assert result.stdout.split() == [auto, "numba", "numpy"]
    assert "Warning" not in result.stderr


def test_random_states_cover_every_support() -> None:
    """The equality tests above see every support polygon: airborne, one wheel, a line, the
    triangle with its diagonal, the quadrilateral; tipping and balanced states."""
    outs = [model("physical", "numpy").evaluate(inp) for inp in random_batches()]
    support = {k for o in outs for k in o.support_count.tolist()}
    edges = {k for o in outs for k in o.edge_count.tolist()}
    assert support == {0, 1, 2, 3, 4} and edges >= {0, 1, 3, 4}
    assert any((~np.isnan(o.edge_margin[:, [4, 5]])).any() for o in outs)          # diagonals
    tipping = np.concatenate([o.tipping for o in outs])
    assert tipping.any() and not tipping.all()


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_read_only_inputs_use_the_compiled_kernels(convention: str) -> None:
    """Read-only arrays (e.g. over a decoded message buffer) give the same outputs and no new
    specialization: numba types them apart, and a second compile costs about a minute."""
    m = model(convention, "numba")
    inp, _ = scenario_batch()
    inp = ModelInput(**{f.name: None if getattr(inp, f.name) is None else getattr(inp, f.name)[:600].copy()
                        for f in fields(inp)})
    want_batch, want_step = m.evaluate(inp), m.step(inp.sample(3))
    before = (len(fastpath._rows_serial.overloads), len(fastpath._chunks_parallel.overloads))
    frozen = {}
    for f in fields(inp):
        a = getattr(inp, f.name)
        if a is not None:
            a = a.copy()
            a.flags.writeable = False
        frozen[f.name] = a
    ro = ModelInput(**frozen)
    assert_same(m.evaluate(ro), want_batch, "read-only batch")
    assert_same(m.step(ro.sample(3)), want_step, "read-only step")
    assert (len(fastpath._rows_serial.overloads), len(fastpath._chunks_parallel.overloads)) == before


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_step_outputs_are_separate_writeable_arrays(convention: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """RoverModel.step's one-sample output (fields as views of three records,
    rover_model._output_compiled): every field C-contiguous and writeable, no two fields sharing a byte.
    A sample whose arrays are not C-contiguous, or read-only, takes the same compiled path (copied,
    not respecialised, not through evaluate) with the attitude given and with the kinematic attitude."""
    from rover_stability.model import rest_pose_kernel

    m = model(convention, "numba")
    inp, _ = scenario_batch()
    part = ModelInput(**{f.name: None if getattr(inp, f.name) is None else getattr(inp, f.name)[:50].copy()
                         for f in fields(inp)})
    out = m.step(part.sample(7))
    arrays = [(f.name, getattr(out, f.name)) for f in fields(out) if f.name not in ("weight", "convention")]
    for name, a in arrays:
        assert a.flags.c_contiguous and a.flags.writeable, name
    for k, (name_a, a) in enumerate(arrays):
        for name_b, b in arrays[k + 1:]:
            assert not np.shares_memory(a, b), (name_a, name_b)
    kinematic = replace(part, attitude=None, angular_velocity=None, angular_acceleration=None)
    want_kinematic = m.step(kinematic.sample(7))
    before = (len(fastpath._rows_serial.overloads), len(rest_pose_kernel._attitude_rows.overloads))
    fortran = ModelInput(**{f.name: None if getattr(part, f.name) is None else np.asfortranarray(getattr(part, f.name))
                            for f in fields(part)})

    def no_evaluate(inp: ModelInput) -> ModelOutput:
        raise AssertionError("step went through evaluate")

    monkeypatch.setattr(m, "evaluate", no_evaluate)
    assert not fortran.sample(7).joint_position.flags.c_contiguous
    assert_same(m.step(fortran.sample(7)), out, "non-contiguous step")
    frozen = {}
    for f in fields(kinematic):
        a = getattr(kinematic, f.name)
        if a is not None:
            a = a.copy()
            a.flags.writeable = False
        frozen[f.name] = a
    assert_same(m.step(ModelInput(**frozen).sample(7)), want_kinematic, "read-only kinematic step")
    assert (len(fastpath._rows_serial.overloads), len(rest_pose_kernel._attitude_rows.overloads)) == before


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_compiled_finish_equals_the_numpy_finish(convention: str) -> None:
    """output_kernel.finish_rows (the numba backend's one output path, RoverModel._output_compiled)
    against RoverModel._output (the numpy backend's `_finish`, its oracle) on the same kernel
    table of the random states (every support, tipping, diagonals, no edge): every field equal
    bit for bit (NaN where NaN), dtypes and shapes too; and the n samples at once equal the
    samples one at a time, bit for bit."""
    from rover_stability.model import rover_model

    m = model(convention, "numba")
    assert m._kernel_params is not None
    checked = 0
    for inp in random_batches():
        kernel_input = rover_model._kernel_input(m._kernel_params, rover_model._contiguous(inp.validated()))
        if kernel_input is None:
            continue
        table = fastpath.evaluate_rows(kernel_input, m._kernel_params)
        ok = np.flatnonzero(table.status == 0)
        rows, in_contact, case = table.rows[:, ok], table.in_contact[:, ok], table.case[ok]
        if checked == 0:
            # a margin or edge margin the model could not compute (NaN) on one sample each, on a
            # side after the first: the minimum must stay NaN (numpy's), never a finite OK value
            rows = rows.copy()
            for j, name in enumerate(("margin", "edge_margin")):
                cols = rover_model._OUT_TAKE[rover_model._columns(name)]
                rows[cols[2], j] = np.nan
        compiled, oracle = m._output_compiled(rows, in_contact, case), m._output(rows, in_contact, case)
        if checked == 0:
            assert np.isnan(oracle.margin_min[0]) or convention == "physical"
        for f in fields(ModelOutput):
            a, b = getattr(compiled, f.name), getattr(oracle, f.name)
            if f.name in ("weight", "convention"):
                assert a == b
                continue
            assert a.dtype == b.dtype and a.shape == b.shape and a.flags.c_contiguous, f.name
            np.testing.assert_array_equal(a, b, err_msg=f.name, strict=True)
        for i in range(0, len(ok), 5):
            one = m._output_compiled(rows[:, i:i + 1], in_contact[:, i:i + 1], case[i:i + 1])
            for f in fields(ModelOutput):
                if f.name not in ("weight", "convention"):
                    np.testing.assert_array_equal(getattr(one, f.name), getattr(compiled, f.name)[i:i + 1],
                                                  err_msg=f.name, strict=True)
        checked += len(ok)
    assert checked > 400


def test_compiled_lifted_wheels_equal_the_numpy_clearance() -> None:
    """output_kernel.lifted_rows (the model stage's wheels off the ground, numba backend) equals
    rest_pose.lifted_wheels(contact_clearance(...)) on the random states' outputs, at several
    tolerances, bit for bit (the same arithmetic), and its 'any' is the numpy one's."""
    from rover_stability.model.output_kernel import lifted_rows
    from rover_stability.model.rest_pose import contact_clearance, lifted_wheels

    m = model("physical", "numba")
    seen = set()
    for inp in random_batches():
        out = m.evaluate(inp)
        ground = inp.ground_height + np.linspace(-0.02, 0.02, 4 * len(inp)).reshape(-1, 4)
        ground[0, 2] = np.nan               # a wheel without a ground height: no wheel lifted (numpy's)
        for tolerance in (0.0, 1e-3, 0.01, 0.05):
            want = lifted_wheels(contact_clearance(out.contact_points[..., 2], ground), tolerance)
            got = np.empty_like(want)
            assert lifted_rows(out.contact_points, ground, tolerance, got) == bool(want.any())
            np.testing.assert_array_equal(got, want, err_msg=str(tolerance))
            seen |= set(want.any(axis=1).tolist())
    assert seen == {False, True}
