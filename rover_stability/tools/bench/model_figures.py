"""The model's figures: ``RoverModel.step`` and ``evaluate`` (numba and numpy backends, one
thread), the plain reference recursion against the fast path (with the agreement asserted) and
Pinocchio's ``rnea`` as the compiled floor. Through RoverModel's public API and the model's
public functions only (no kernel internals). Keys: :data:`MODEL_KEYS` (defined in the package
docstring); sample counts: :data:`FULL` / :data:`SHORT`."""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rover_stability.tools.bench.options import BenchError

MODEL_KEYS: tuple[str, ...] = (
    "step_us_p50",
    "step_us_p99",
    "step_us_mean",
    "step_cycles",
    "step_rate_hz",
    "step_kinematic_us_p50",
    "batch_samples_per_s",
    "batch_samples",
    "batch_threads",
    "step_numpy_us_p50",
    "step_numpy_us_p99",
    "step_numpy_over_step",
    "numpy_step_every",
    "batch_one_thread_samples_per_s",
    "batch_numpy_samples_per_s",
    "batch_over_numpy",
    "reference_over_step",
    "reference_us_per_sample",
    "fastpath_us_per_sample",
    "fastpath_batch_us_per_sample",
    "reference_over_fastpath",
    "reference_over_fastpath_batch",
    "reference_samples",
    "reference_max_abs_diff_random",
    "reference_max_scaled_diff_scenarios",
    "reference_max_abs_diff_scenarios",
    "pinocchio_rnea_us",
    "fastpath_over_pinocchio",
)


@dataclass(frozen=True)
class ModelSampling:
    """How many samples each model figure takes (the same figures in every mode).

    step_cycles: at least this many step samples (all scenarios, generated at the lowest integer
    rate that gives them), of which every step_every-th is timed; kinematic_every: every k-th of
    those again with the kinematic attitude; warmup_steps: untimed steps first; batch_rate_hz:
    the scenarios' rate for the batch figures; numpy_step_every: the numpy path's step on every
    k-th step sample; numpy_batch_every: its evaluate on every k-th scenario; reference_samples:
    step samples for the reference recursion; random_states: random states of the agreement
    check; pinocchio_calls x pinocchio_repeats: pin.rnea calls (best of the repeats)."""

    step_cycles: int
    step_every: int
    kinematic_every: int
    warmup_steps: int
    batch_rate_hz: float
    numpy_step_every: int
    numpy_batch_every: int
    reference_samples: int
    random_states: int
    pinocchio_calls: int
    pinocchio_repeats: int


#: The full run.
FULL = ModelSampling(step_cycles=20000, step_every=1, kinematic_every=20, warmup_steps=200,
                     batch_rate_hz=100.0, numpy_step_every=4, numpy_batch_every=1, reference_samples=2000,
                     random_states=200, pinocchio_calls=20000, pinocchio_repeats=5)
#: --short: every third sample at the lowest rate (1 Hz: ~2 000 step samples), the batch at
#: 10 Hz (still >= 512 samples per scenario: the parallel kernel), the numpy path on every 8th
#: step sample and every 3rd scenario, 40 + 40 reference states, a tenth of the Pinocchio calls.
SHORT = ModelSampling(step_cycles=2000, step_every=3, kinematic_every=20, warmup_steps=50,
                      batch_rate_hz=10.0, numpy_step_every=8, numpy_batch_every=3, reference_samples=40,
                      random_states=40, pinocchio_calls=2000, pinocchio_repeats=3)


def _percentiles(x_us: np.ndarray) -> dict[str, float]:
    return {"p50": float(np.percentile(x_us, 50)), "p99": float(np.percentile(x_us, 99)), "mean": float(np.mean(x_us))}


def step_samples(params: Any, min_cycles: int = 20000) -> tuple[list[Any], float]:
    """One-sample inputs of every thesis scenario, generated at the lowest integer rate that
    gives at least min_cycles samples in all; returns (samples, rate)."""
    from rover_stability.scenarios.thesis_scenarios import generate, list_scenarios

    specs = list_scenarios()
    rate = float(math.ceil(min_cycles / sum(s.duration for s in specs)))
    samples = []
    for spec in specs:
        inp = generate(spec, params, rate).model_input()
        samples += [inp.sample(i) for i in range(len(inp))]
    return samples, rate


def scenario_inputs(params: Any, rate_hz: float) -> list[Any]:
    """The ModelInput of every thesis scenario at rate_hz (the batch figures' inputs)."""
    from rover_stability.scenarios.thesis_scenarios import generate, list_scenarios

    return [generate(spec, params, rate_hz).model_input() for spec in list_scenarios()]


def bench_step(model: Any, samples: list[Any], kinematic_every: int = 20, warmup: int = 200) -> dict[str, float]:
    """Time model.step on every sample (after a warm-up), and with the kinematic attitude on
    every kinematic_every-th one."""
    clock = time.perf_counter_ns
    for s in samples[:warmup]:
        model.step(s)
    t = np.empty(len(samples))
    for i, s in enumerate(samples):
        t0 = clock()
        model.step(s)
        t[i] = clock() - t0
    kin = [
        replace(s, attitude=None, angular_velocity=None, angular_acceleration=None) for s in samples[::kinematic_every]
    ]
    tk = np.empty(len(kin))
    for i, s in enumerate(kin):
        t0 = clock()
        model.step(s)
        tk[i] = clock() - t0
    p = _percentiles(t / 1e3)
    return {
        "step_us_p50": p["p50"],
        "step_us_p99": p["p99"],
        "step_us_mean": p["mean"],
        "step_cycles": float(len(samples)),
        "step_kinematic_us_p50": float(np.percentile(tk / 1e3, 50)),
    }


def bench_batch(model: Any, inputs: list[Any]) -> dict[str, float]:
    """RoverModel.evaluate over `inputs` (scenario_inputs: generating them is not timed)."""
    model.evaluate(inputs[0].sample(0))
    total, elapsed = 0, 0.0
    for inp in inputs:
        t0 = time.perf_counter()
        model.evaluate(inp)
        elapsed += time.perf_counter() - t0
        total += len(inp)
    return {"batch_samples_per_s": total / elapsed, "batch_samples": float(total)}


def bench_backends(params: Any, samples: list[Any], inputs: list[Any], step_p50_us: float, batch_per_s: float,
                   numpy_step_every: int = 4, numpy_batch_every: int = 1) -> dict[str, float]:
    """The same-run references: the numpy path's step (every numpy_step_every-th sample) and
    batch (every numpy_batch_every-th input), and the numba batch on one thread (every input)."""
    from rover_stability.model.rover_model import RoverModel

    numpy_model = RoverModel(params, "physical", backend="numpy")
    p = bench_step(numpy_model, samples[::numpy_step_every], kinematic_every=10**9)
    out = {
        "step_numpy_us_p50": p["step_us_p50"],
        "step_numpy_us_p99": p["step_us_p99"],
        "step_numpy_over_step": p["step_us_p50"] / step_p50_us,
        "numpy_step_every": float(numpy_step_every),
    }
    out["batch_numpy_samples_per_s"] = bench_batch(numpy_model, inputs[::numpy_batch_every])["batch_samples_per_s"]
    out["batch_over_numpy"] = batch_per_s / out["batch_numpy_samples_per_s"]
    model = RoverModel(params, "physical")
    out["batch_one_thread_samples_per_s"] = math.nan
    if model.backend == "numba":
        import numba

        threads = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            out["batch_one_thread_samples_per_s"] = bench_batch(model, inputs)["batch_samples_per_s"]
        finally:
            numba.set_num_threads(threads)
    return out


def _thesis_state(inp: Any) -> dict[str, np.ndarray]:
    """The thesis-frame quantities of ModelInput samples (N, ...) the recursion takes."""
    from rover_stability.model import frames as fr

    return {
        "q": fr.joints_to_thesis_legs(inp.joint_position),
        "qd": fr.joints_to_thesis_legs(inp.joint_velocity),
        "qdd": fr.joints_to_thesis_legs(inp.joint_acceleration),
        "att": fr.attitude_from_rep(inp.attitude),
        "w0": fr.vec_from_rep(inp.angular_velocity),
        "wd0": fr.vec_from_rep(inp.angular_acceleration),
        "a0": fr.vec_from_rep(inp.linear_acceleration),
        "bz": fr.wheels_from_physical(inp.slope_longitudinal),
        "by": fr.wheels_from_physical(inp.slope_lateral),
    }


def _fast_path(params: Any, s: dict[str, np.ndarray], fc: np.ndarray) -> tuple[np.ndarray, ...]:
    """The vectorised recursion (public functions) -> Q (N, 4, 4), force, moment (N, 3)."""
    from rover_stability.model import dynamics as dyn
    from rover_stability.model import kinematics as kin

    frames = kin.leg_frames(params, s["q"], s["bz"], s["att"])
    loads = dyn.link_loads(
        params, frames, dyn.forward_recursion(frames, s["qd"], s["qdd"], s["w0"], s["wd0"], s["a0"]), "physical"
    )
    uw = dyn.universal_wrench(loads, frames.contact, fc)
    return dyn.joint_torques(frames, loads, fc), uw.force, uw.moment


def _rows(s: dict[str, np.ndarray], i: int) -> dict[str, np.ndarray]:
    return {k: v[i : i + 1] for k, v in s.items()}


def bench_reference(model: Any, params: Any, samples: list[Any], n: int, random_states: int = 200) -> dict[str, float]:
    """reference_step vs the fast path on n of the samples; asserts their agreement (there and
    on `random_states` random states)."""
    from rover_stability.model import frames as fr
    from rover_stability.model import kinematics as kin
    from rover_stability.model.reference.recursion import reference_step
    from rover_stability.model.rover_model import ModelInput

    picked = samples[:: max(1, len(samples) // n)][:n]
    inp = ModelInput.concatenate(picked)
    s = _thesis_state(inp)
    N = fr.wheels_from_physical(model.evaluate(inp).normal_force)  # (n, 4) thesis order
    fc = N[..., None] * kin.surface_normals(s["bz"], s["by"])
    clock = time.perf_counter_ns
    ref, t_ref, t_fast = [], 0, 0
    for i in range(len(picked)):
        t0 = clock()
        r = reference_step(
            params,
            s["q"][i],
            s["qd"][i],
            s["qdd"][i],
            s["att"][i],
            s["w0"][i],
            s["wd0"][i],
            s["a0"][i],
            s["bz"][i],
            fc[i],
            -1.0,
        )
        t1 = clock()
        _fast_path(params, _rows(s, i), fc[i : i + 1])
        t_fast += clock() - t1
        t_ref += t1 - t0
        ref.append(r)
    t0 = clock()
    Q, force, moment = _fast_path(params, s, fc)
    t_batch = clock() - t0
    # agreement on the scenario samples, relative to the wheels' centripetal load
    scale = np.maximum(1.0, params.masses[4] * np.max(s["qd"][:, :, 3] ** 2, axis=1) * params.a[3])
    diff = np.array(
        [
            max(np.abs(Q[i] - r["Q"]).max(), np.abs(force[i] - r["force"]).max(), np.abs(moment[i] - r["moment"]).max())
            for i, r in enumerate(ref)
        ]
    )
    scaled = float(np.max(diff / scale))
    if not scaled <= 1e-12:
        raise BenchError(
            f"fast path and reference recursion disagree on the scenario samples: {scaled:.3g} "
            "(relative to m4 qd4^2 a4) > 1e-12"
        )
    random_diff = _reference_random_check(params, n=random_states)
    if not random_diff <= 1e-12:
        raise BenchError(f"fast path and reference recursion disagree on random states: {random_diff:.3g} > 1e-12")
    n_s = len(picked)
    ref_us, fast_us, batch_us = t_ref / n_s / 1e3, t_fast / n_s / 1e3, t_batch / n_s / 1e3
    return {
        "reference_us_per_sample": ref_us,
        "fastpath_us_per_sample": fast_us,
        "fastpath_batch_us_per_sample": batch_us,
        "reference_over_fastpath": ref_us / fast_us,
        "reference_over_fastpath_batch": ref_us / batch_us,
        "reference_samples": float(n_s),
        "reference_max_abs_diff_random": random_diff,
        "reference_max_scaled_diff_scenarios": scaled,
        "reference_max_abs_diff_scenarios": float(diff.max()),
    }


def _reference_random_check(params: Any, n: int = 200, seed: int = 7) -> float:
    """Largest |fast - reference| over random states with moderate rates (test_model_api's
    generator): joint torques, universal force and moment."""
    from rover_stability.model import kinematics as kin
    from rover_stability.model.reference.recursion import reference_step

    rng = np.random.default_rng(seed)
    q, qd, qdd = (rng.normal(size=(n, 4, 4)) * f for f in (0.6, 1.0, 1.0))
    for a in (q, qd, qdd):
        a[:, 1, :2] = a[:, 0, :2]
        a[:, 3, :2] = a[:, 2, :2]
    s = {
        "q": q,
        "qd": qd,
        "qdd": qdd,
        "att": rng.normal(size=(n, 3)) * 0.3,
        "w0": rng.normal(size=(n, 3)),
        "wd0": rng.normal(size=(n, 3)),
        "a0": rng.normal(size=(n, 3)),
        "bz": rng.normal(size=(n, 4)) * 0.3,
        "by": rng.normal(size=(n, 4)) * 0.3,
    }
    fc = rng.uniform(0, 20, size=(n, 4))[..., None] * kin.surface_normals(s["bz"], s["by"])
    Q, force, moment = _fast_path(params, s, fc)
    worst = 0.0
    for i in range(n):
        r = reference_step(
            params, q[i], qd[i], qdd[i], s["att"][i], s["w0"][i], s["wd0"][i], s["a0"][i], s["bz"][i], fc[i], -1.0
        )
        worst = max(
            worst,
            np.abs(Q[i] - r["Q"]).max(),
            np.abs(force[i] - r["force"]).max(),
            np.abs(moment[i] - r["moment"]).max(),
        )
    return float(worst)


def bench_pinocchio(params: Any, fastpath_us: float, calls: int = 20000, repeats: int = 5) -> dict[str, float]:
    """pin.rnea per call on the floating-base rover model (best of `repeats` runs of `calls`)."""
    import pinocchio as pin

    from rover_stability.model.reference.pinocchio_model import benchmark_inputs

    model, data, q, v, a, fext = benchmark_inputs(params)
    rnea = pin.rnea
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            rnea(model, data, q, v, a, fext)
        best = min(best, (time.perf_counter() - t0) / calls * 1e6)
    return {"pinocchio_rnea_us": best, "fastpath_over_pinocchio": fastpath_us / best}


def bench_model(params: Any, sampling: ModelSampling, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Every model figure (:data:`MODEL_KEYS`), plus ``model_backend`` (the backend that ran;
    the runner moves it into ``machine``)."""
    from rover_stability.model.rover_model import RoverModel
    from rover_stability.tools.bench.machine import numba_threads

    model = RoverModel(params, "physical")
    log("model: step ...")
    samples, rate = step_samples(params, sampling.step_cycles)
    samples = samples[:: sampling.step_every]
    out: dict[str, Any] = {"step_rate_hz": rate, "model_backend": model.backend}
    out.update(bench_step(model, samples, sampling.kinematic_every, sampling.warmup_steps))
    log("model: batch ...")
    inputs = scenario_inputs(params, sampling.batch_rate_hz)
    out.update(bench_batch(model, inputs))
    out["batch_threads"] = float(numba_threads(model))
    log("model: the numpy path and one thread, for reference ...")
    out.update(bench_backends(params, samples, inputs, out["step_us_p50"], out["batch_samples_per_s"],
                              sampling.numpy_step_every, sampling.numpy_batch_every))
    log("model: reference recursion and Pinocchio ...")
    out.update(bench_reference(model, params, samples, sampling.reference_samples, sampling.random_states))
    out.update(bench_pinocchio(params, out["fastpath_us_per_sample"], sampling.pinocchio_calls,
                               sampling.pinocchio_repeats))
    out["reference_over_step"] = out["reference_us_per_sample"] / out["step_us_p50"]
    return out
