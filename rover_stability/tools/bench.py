"""``rover-stability bench [--short] [--json FILE]``: how fast the model and the node are.

Figures (JSON keys; the table prints them with their targets):

* ``step_us_p50``, ``step_us_p99``, ``step_us_mean``: one ``RoverModel.step`` (validation,
  attitude, four-leg kinematics and Newton-Euler recursion, normal forces, critical moments,
  margins, outputs) timed call by call over ``step_cycles`` (>= 20 000) samples of every thesis
  scenario (scenarios.list_scenarios(), generated at ``step_rate_hz``), physical convention,
  attitude and rates given (the node's default: attitude from the IMU). ``step_kinematic_us_p50``:
  the same with the kinematic attitude (joints + terrain) on a subset.
  ``machine.model_backend``: the backend that ran (numba unless ROVER_STABILITY_FASTPATH=0).
* ``batch_samples_per_s``: ``RoverModel.evaluate`` over every thesis scenario at 100 Hz
  (``batch_samples`` samples in all; generating the inputs is not timed); ``batch_threads``:
  numba's threads for it.
* Same-run references for the backends (model.py, kernel.py): ``step_numpy_us_p50/p99`` (the
  numpy path's step on every ``numpy_step_every``-th step sample), ``step_numpy_over_step``
  (p50 ratio), ``batch_one_thread_samples_per_s`` (evaluate with numba on one thread),
  ``batch_numpy_samples_per_s`` (the numpy path's evaluate) and ``batch_over_numpy``.
* Reference recursion vs fast path, on ``reference_samples`` of the step samples (contact
  forces: the model's normal forces): ``reference_us_per_sample`` (dynamics_reference.
  reference_step, the plain link-by-link Python loop), ``fastpath_us_per_sample`` (leg_frames,
  forward_recursion, link_loads, universal_wrench, joint_torques for one sample),
  ``fastpath_batch_us_per_sample`` (the same for all these samples at once) and the ratios;
  ``reference_over_step``: reference_us_per_sample / step_us_p50 (the whole compiled step,
  contact and margins included, against the reference's recursion alone).
  The benchmark asserts that both give the same joint torques and universal wrench: to 1e-12
  absolute on random states with moderate rates (as test_model_api does), and on the scenario
  samples to 1e-12 relative to the wheels' centripetal load m4 qd4^2 a4 (the thesis scenarios
  spin the wheels at up to 20 000 rad/s: then both implementations carry rounding noise of that
  load times 1e-16, about 1e-9 N, in terms that cancel).
* ``pinocchio_rnea_us`` and ``fastpath_over_pinocchio``: Pinocchio's compiled ``pin.rnea`` on
  the equivalent floating-base model (pinocchio_model.benchmark_inputs), the compiled floor.
* Node (``stability_monitor`` started as a child process with its params file, over real DDS
  on localhost, its own ROS_DOMAIN_ID): this process publishes /joint_states, /imu/data and
  /terrain (a thesis scenario sampled at the input rate, looped, stamps 1/rate apart) and
  receives /stability/margin and /diagnostics.
  ``node_max_rate_hz``: the highest joint-state rate (imu and terrain at the same rate) with zero
  dropped cycles (every joint state answered by a margin with its stamp, none UNKNOWN) over a
  window of ``node_rate_window_s`` s (30 s; --short: 2 s), searched by doubling then bisecting.
  ``node_latency_ms_p50/p99``: at 500 Hz, end to end from this process's send time of a joint
  state to its receive time of the margin with the same stamp (both clocks in this process);
  ``node_compute_ms_mean/max``: the node's own compute time per cycle (its /diagnostics: the
  pipeline's cycle, model step included). ``node_cpu_ms_per_cycle``: the node process's CPU
  time (/proc/<pid>/stat) per cycle at node_max_rate_hz (everything: executor, conversions,
  pipeline, publishing); ``bench_cpu_ms_per_cycle``: this process's.
  ``node_latency_at_max_rate_ms_p50/p99``: the same at node_max_rate_hz.
  ``node_rss_mb``: the node's VmRSS (/proc/<pid>/status) after ``node_rss_duration_s`` s at 500 Hz
  (600 s; --short: 10 s); ``node_rss_growth_mb``: its growth over that run (from the end of a
  warm-up). ``node_dropped_at_500hz``: cycles without a margin in that run.
* Offline evaluation (evaluate_* keys, same run, one bag) and with ``--fleet`` the fleet
  scaling (fleet_* keys): see :mod:`rover_stability.tools.bench_evaluate`.
* ``machine``: CPU model, cores, load averages, Python/numpy versions, numpy's SIMD, the
  OPENBLAS_* / *_NUM_THREADS environment.
"""
from __future__ import annotations

import json
import math
import os
import platform
import struct
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Optional

import numpy as np

from rover_stability.model.margins import UNKNOWN
from rover_stability.pipeline.stamps import split_ns, stamp_ns
from rover_stability.results.messages import MARGIN_KEY, OUTPUT_TOPICS
from rover_stability.tools.bench_evaluate import EVALUATE_KEYS

#: Targets on the project's 2-core machine (key: (comparison, value)).
TARGETS: dict[str, tuple[str, float]] = {
    "step_us_p50": ("<=", 150.0), "step_us_p99": ("<=", 400.0), "batch_samples_per_s": (">=", 300000.0),
    "node_max_rate_hz": (">=", 1000.0), "node_latency_ms_p99": ("<=", 2.0), "node_rss_mb": ("<=", 200.0),
    "node_rss_growth_mb": ("<=", 5.0),
    "evaluate_no_bag_over_cycle_by_cycle": (">=", 10.0), "evaluate_over_cycle_by_cycle": (">=", 10.0),
    "evaluate_no_bag_time_over_decode": ("<=", 2.0),
}
#: Keys every result has (numbers; `machine` is a dict of facts).
NUMERIC_KEYS: tuple[str, ...] = (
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
    "node_max_rate_hz",
    "node_rate_window_s",
    "node_latency_ms_p50",
    "node_latency_ms_p99",
    "node_latency_at_max_rate_ms_p50",
    "node_latency_at_max_rate_ms_p99",
    "node_compute_ms_mean",
    "node_compute_ms_max",
    "node_cpu_ms_per_cycle",
    "bench_cpu_ms_per_cycle",
    "node_rss_mb",
    "node_rss_start_mb",
    "node_rss_growth_mb",
    "node_rss_duration_s",
    "node_dropped_at_500hz",
    "node_sent_at_500hz",
    "elapsed_s",
) + EVALUATE_KEYS
LATENCY_RATE_HZ = 500.0
#: The node's margin topic (outputs.OUTPUT_TOPICS) and the standard /diagnostics topic (ros/node.OUTPUT_TOPICS).
_MARGIN_TOPIC = OUTPUT_TOPICS[MARGIN_KEY][0]
_DIAGNOSTICS_TOPIC = "/diagnostics"
#: Scenario published to the node (sinusoidal surface, four wheels), its loop length (s).
NODE_SCENARIO = (9, 1)
NODE_LOOP_S = 4.0


class BenchError(RuntimeError):
    """The benchmark cannot run (node did not start, inputs not matched, results disagree)."""


@dataclass
class BenchOptions:
    """short: CI mode (under a minute; figures only indicative); json: output file; params_file: node params (None: the
    default config/stability_monitor.yaml); domain_id: None = ROS_DOMAIN_ID if set (not 0),
    else one derived from the process id; node: False skips the node figures (NaN); evaluate:
    False skips the offline-evaluation figures (NaN); fleet: True adds the fleet scaling."""

    short: bool = False
    json: Optional[Path] = None
    params_file: Optional[Path] = None
    domain_id: Optional[int] = None
    node: bool = True
    evaluate: bool = True
    fleet: bool = False


# --- machine ----------------------------------------------------------------------------------


def machine_facts() -> dict[str, Any]:
    """CPU, cores, load, Python/numpy versions, BLAS-related environment."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    simd: dict[str, Any] = {}
    try:
        from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__

        simd = {
            "baseline": list(__cpu_baseline__),
            "dispatch_found": [f for f in __cpu_dispatch__ if __cpu_features__.get(f)],
        }
    except ImportError:
        pass
    env = {
        k: os.environ.get(k)
        for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    }
    return {
        "cpu_model": cpu,
        "cores": os.cpu_count(),
        "cores_available": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "numpy_simd": simd,
        "blas_env": env,
        "loadavg_start": list(os.getloadavg()),
    }


# --- model --------------------------------------------------------------------------------------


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


def bench_step(model: Any, samples: list[Any], kinematic_every: int = 20) -> dict[str, float]:
    """Time model.step on every sample (after a warm-up), and with the kinematic attitude on
    every kinematic_every-th one."""
    clock = time.perf_counter_ns
    for s in samples[:200]:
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


def bench_batch(model: Any, params: Any, rate_hz: float = 100.0) -> dict[str, float]:
    """RoverModel.evaluate over every thesis scenario at rate_hz (input generation not timed)."""
    from rover_stability.scenarios.thesis_scenarios import generate, list_scenarios

    inputs = [generate(spec, params, rate_hz).model_input() for spec in list_scenarios()]
    model.evaluate(inputs[0].sample(0))
    total, elapsed = 0, 0.0
    for inp in inputs:
        t0 = time.perf_counter()
        model.evaluate(inp)
        elapsed += time.perf_counter() - t0
        total += len(inp)
    return {"batch_samples_per_s": total / elapsed, "batch_samples": float(total)}


def bench_backends(
    params: Any, samples: list[Any], step_p50_us: float, batch_per_s: float, numpy_step_every: int = 4
) -> dict[str, float]:
    """The same-run references: the numpy path's step and batch, and the numba batch on one thread."""
    from rover_stability.model.rover_model import RoverModel

    numpy_model = RoverModel(params, "physical", backend="numpy")
    p = bench_step(numpy_model, samples[::numpy_step_every], kinematic_every=10**9)
    out = {
        "step_numpy_us_p50": p["step_us_p50"],
        "step_numpy_us_p99": p["step_us_p99"],
        "step_numpy_over_step": p["step_us_p50"] / step_p50_us,
        "numpy_step_every": float(numpy_step_every),
    }
    out["batch_numpy_samples_per_s"] = bench_batch(numpy_model, params)["batch_samples_per_s"]
    out["batch_over_numpy"] = batch_per_s / out["batch_numpy_samples_per_s"]
    model = RoverModel(params, "physical")
    out["batch_one_thread_samples_per_s"] = math.nan
    if model.backend == "numba":
        import numba

        threads = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            out["batch_one_thread_samples_per_s"] = bench_batch(model, params)["batch_samples_per_s"]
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


def bench_reference(model: Any, params: Any, samples: list[Any], n: int) -> dict[str, float]:
    """reference_step vs the fast path on n of the samples; asserts their agreement."""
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
    random_diff = _reference_random_check(params)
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


def bench_pinocchio(params: Any, fastpath_us: float, calls: int = 20000) -> dict[str, float]:
    """pin.rnea per call on the floating-base rover model (best of 5 runs of `calls`)."""
    import pinocchio as pin

    from rover_stability.model.reference.pinocchio_model import benchmark_inputs

    model, data, q, v, a, fext = benchmark_inputs(params)
    rnea = pin.rnea
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(calls):
            rnea(model, data, q, v, a, fext)
        best = min(best, (time.perf_counter() - t0) / calls * 1e6)
    return {"pinocchio_rnea_us": best, "fastpath_over_pinocchio": fastpath_us / best}


# --- node -----------------------------------------------------------------------------------------


def choose_domain(requested: Optional[int]) -> int:
    """The benchmark's ROS_DOMAIN_ID: requested, else the environment's (when set by a caller,
    e.g. a test fixture, and not 0), else 1..100 from the process id (never 42)."""
    from rover_stability.ros import dds_environment

    return int(requested) if requested is not None else dds_environment.domain_id()


def _cpu_s(pid: int) -> float:
    """User + system CPU time (s) of process pid so far (/proc/<pid>/stat)."""
    fields_ = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields_[11]) + int(fields_[12])) / os.sysconf("SC_CLK_TCK")


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise BenchError(f"no VmRSS for pid {pid}")


class _Inputs:
    """Serialized /imu/data, /terrain and /joint_states messages of a scenario loop at one rate;
    each published copy gets its header stamp patched in (CDR: int32 sec, uint32 nanosec after
    the 4-byte encapsulation header)."""

    def __init__(self, rate_hz: float, params: Any) -> None:
        from rover_stability.bag import bag_io as bagio
        from rover_stability.bag.typestore import typestore
        from rover_stability.scenarios.thesis_scenarios import generate, get_scenario

        store = typestore()
        names = {
            "imu": "sensor_msgs/msg/Imu",
            "terrain": "rover_stability_msgs/msg/TerrainContact",
            "joint_states": "sensor_msgs/msg/JointState",
        }
        series = generate(replace(get_scenario(*NODE_SCENARIO), duration=NODE_LOOP_S), params, rate_hz)
        self.msgs: dict[str, list[bytes]] = {k: [] for k in names}
        for kind, _, msg in bagio.scenario_messages(series, store):
            self.msgs[kind].append(bytes(store.serialize_cdr(msg, names[kind])))
        self.n = len(self.msgs["joint_states"])
        self.period_ns = int(round(1e9 / rate_hz))

    def stamped(self, kind: str, k: int, stamp_ns: int) -> bytes:
        """Message k (looped) of `kind` with header stamp stamp_ns."""
        buf = bytearray(self.msgs[kind][k % self.n])
        struct.pack_into("<iI", buf, 4, *split_ns(stamp_ns))
        return bytes(buf)


class _Client:
    """The benchmark's rclpy node: input publishers, /stability/margin and /diagnostics
    subscriptions on a background executor thread."""

    def __init__(self, settings: dict[str, Any]) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import Imu, JointState

        from rover_stability.results.qos import input_qos, output_qos
        from rover_stability.ros.qos import to_rclpy
        from rover_stability.ros.spinner import BackgroundSpinner, create_executor
        from rover_stability_msgs.msg import StabilityMargin, TerrainContact

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f"rover_stability_bench_{os.getpid()}", context=self.context)
        in_qos = to_rclpy(input_qos(settings["input_reliability"], settings["input_depth"]))
        self.pubs = {
            "joint_states": self.node.create_publisher(JointState, settings["joint_states_topic"], in_qos),
            "imu": self.node.create_publisher(Imu, settings["imu_topic"], in_qos),
            "terrain": self.node.create_publisher(TerrainContact, settings["terrain_topic"], in_qos),
        }
        out_qos = to_rclpy(output_qos(100000))
        self.lock = threading.Lock()
        self.received: dict[int, tuple[int, int]] = {}  # stamp ns -> (receive ns, level)
        self.compute_ms: list[tuple[float, float]] = []  # per diagnostics period: (mean, max)
        self.node.create_subscription(StabilityMargin, _MARGIN_TOPIC, self._on_margin, out_qos)
        self.node.create_subscription(DiagnosticArray, _DIAGNOSTICS_TOPIC, self._on_diagnostics, 10)
        self.executor = create_executor(context=self.context)  # the node's executor kind
        self.executor.add_node(self.node)
        self._spinner = BackgroundSpinner(self.executor, "bench-executor")

    @property
    def error(self) -> Optional[BaseException]:
        return self._spinner.error

    def _on_margin(self, msg: Any) -> None:
        t = time.perf_counter_ns()
        stamp = stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)
        with self.lock:
            self.received[stamp] = (t, int(msg.level))

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if "compute time mean (ms)" in values:
                try:
                    mean, mx = float(values["compute time mean (ms)"]), float(values["compute time max (ms)"])
                except ValueError:
                    continue
                if math.isfinite(mean) and math.isfinite(mx):
                    with self.lock:
                        self.compute_ms.append((mean, mx))

    def matched(self) -> bool:
        return (
            all(p.get_subscription_count() > 0 for p in self.pubs.values())
            and self.node.count_publishers(_MARGIN_TOPIC) > 0
        )

    def close(self) -> None:
        self._spinner.stop(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@dataclass
class _RunResult:
    rate_hz: float
    sent: int
    answered: int
    unknown: int
    latencies_ms: np.ndarray
    achieved_hz: float
    node_cpu_ms_per_cycle: float = math.nan  # the node's CPU time over the window / cycles
    bench_cpu_ms_per_cycle: float = math.nan  # this process's (publishing, receiving)

    @property
    def dropped(self) -> int:
        return self.sent - self.answered

    @property
    def clean(self) -> bool:
        return self.sent > 0 and self.dropped == 0 and self.unknown == 0


class _NodeBench:
    """A started node plus the client; `run(rate, seconds)` publishes and counts."""

    def __init__(self, params_file: Path, params: Any, log: Callable[[str], None]) -> None:
        from rover_stability.pipeline.monitor_settings import SPECS, params_file_values
        from rover_stability.ros.node_process import NodeProcess

        names = ("joint_states_topic", "imu_topic", "terrain_topic", "input_reliability", "input_depth")
        self.settings = {s.name: s.default for s in SPECS if s.name in names}  # the node's defaults
        self.settings.update({k: v for k, v in params_file_values(params_file).items() if k in self.settings})
        self.params = params
        self.log = log
        self.node = NodeProcess(params_file).start()
        self.client = _Client(self.settings)
        self.k = 0  # message index of the scenario loop
        self.stamp_ns = 1_800_000_000 * 1_000_000_000  # increases by 1/rate per step, across runs
        self._inputs: dict[float, _Inputs] = {}
        deadline = time.monotonic() + 60.0
        while not self.client.matched():
            if not self.node.alive():
                raise BenchError(
                    f"stability_monitor exited with code {self.node.returncode()}:\n{self.node.log_tail()}"
                )
            if time.monotonic() > deadline:
                raise BenchError(
                    "stability_monitor not matched on /joint_states, /imu/data, /terrain and "
                    f"/stability/margin within 60 s:\n{self.node.log_tail()}"
                )
            time.sleep(0.05)

    @property
    def pid(self) -> int:
        pid = self.node.pid
        assert pid is not None
        return pid

    def inputs(self, rate_hz: float) -> _Inputs:
        if rate_hz not in self._inputs:
            self._inputs = {rate_hz: _Inputs(rate_hz, self.params)}
        return self._inputs[rate_hz]

    def run(
        self,
        rate_hz: float,
        seconds: float,
        warmup_s: float = 1.0,
        drain_s: float = 1.5,
        on_tick: Optional[Callable[[float], None]] = None,
    ) -> _RunResult:
        """Publish imu, terrain and joint states at rate_hz for warmup_s + seconds; count the
        margins of the joint states of the last `seconds` (after drain_s)."""
        inputs = self.inputs(rate_hz)
        pubs = self.client.pubs
        period = 1.0 / rate_hz
        n_warm, n_run = int(round(warmup_s * rate_hz)), int(round(seconds * rate_hz))
        sent: dict[int, int] = {}
        clock = time.perf_counter
        start = t_run = clock()
        next_tick = start + 1.0
        for j in range(n_warm + n_run):
            target = start + j * period
            now = clock()
            if target > now:
                time.sleep(target - now)
            k, stamp = self.k, self.stamp_ns
            self.k += 1
            self.stamp_ns += inputs.period_ns
            pubs["imu"].publish(inputs.stamped("imu", k, stamp))
            pubs["terrain"].publish(inputs.stamped("terrain", k, stamp))
            data = inputs.stamped("joint_states", k, stamp)
            if j >= n_warm:
                sent[stamp] = time.perf_counter_ns()
            pubs["joint_states"].publish(data)
            if j == n_warm:
                t_run = clock()
                cpu0, own0 = _cpu_s(self.pid), time.process_time()
            if on_tick is not None and now >= next_tick:
                on_tick(now - start)
                next_tick += 1.0
        achieved = n_run / (clock() - t_run) if n_run else 0.0
        node_cpu = (_cpu_s(self.pid) - cpu0) * 1e3 / n_run if n_run else math.nan
        own_cpu = (time.process_time() - own0) * 1e3 / n_run if n_run else math.nan
        time.sleep(drain_s)
        if self.client.error is not None:
            raise BenchError(f"benchmark executor failed: {self.client.error}")
        if not self.node.alive():
            raise BenchError(f"stability_monitor exited with code {self.node.returncode()}:\n{self.node.log_tail()}")
        with self.client.lock:
            got = {s: self.client.received[s] for s in sent if s in self.client.received}
            self.client.received.clear()
        lat = np.array([(got[s][0] - sent[s]) / 1e6 for s in got]) if got else np.array([math.nan])
        unknown = sum(1 for v in got.values() if v[1] == UNKNOWN)
        return _RunResult(rate_hz, len(sent), len(got), unknown, lat, achieved, node_cpu, own_cpu)

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            self.node.close()


def find_max_rate(
    bench: _NodeBench,
    window_s: float,
    log: Callable[[str], None],
    start_hz: float = 125.0,
    limit_hz: float = 4000.0,
    bisections: int = 3,
) -> tuple[float, Optional[_RunResult]]:
    """The highest rate with a clean run of window_s: double from start_hz until a run drops a
    cycle, then bisect between the last clean and the first failing rate."""

    def attempt(rate: float) -> _RunResult:
        r = bench.run(rate, window_s)
        log(
            f"  node at {rate:7.1f} Hz: sent {r.sent}, answered {r.answered}, dropped {r.dropped}, "
            f"unknown {r.unknown}, achieved {r.achieved_hz:.1f} Hz, latency p50 "
            f"{np.nanpercentile(r.latencies_ms, 50):.2f} ms, CPU per cycle: node {r.node_cpu_ms_per_cycle:.2f} ms, "
            f"bench {r.bench_cpu_ms_per_cycle:.2f} ms -> {'ok' if r.clean else 'FAIL'}"
        )
        time.sleep(1.0)  # let a backlog drain
        return r

    best, best_run = 0.0, None
    rate = start_hz
    fail = None
    while rate <= limit_hz:
        r = attempt(rate)
        if not r.clean:
            fail = rate
            break
        best, best_run = rate, r
        rate *= 2.0
    if fail is None:
        return best, best_run
    lo, hi = best, fail
    for _ in range(bisections):
        mid = round((lo + hi) / 2.0, 1)
        if mid <= 0.0 or hi - lo < 5.0:
            break
        r = attempt(mid)
        if r.clean:
            lo, best, best_run = mid, mid, r
        else:
            hi = mid
    return best, best_run


def bench_node(opts: BenchOptions, params: Any, log: Callable[[str], None]) -> dict[str, float]:
    """The node figures (see the module docstring)."""
    from rover_stability.pipeline.monitor_settings import default_params_file

    params_file = Path(opts.params_file) if opts.params_file is not None else default_params_file()
    window = 2.0 if opts.short else 30.0
    rss_duration = 10.0 if opts.short else 600.0
    out: dict[str, float] = {"node_rate_window_s": window, "node_rss_duration_s": rss_duration}
    log(f"node: {params_file}, domain {os.environ['ROS_DOMAIN_ID']}")
    bench = _NodeBench(params_file, params, log)
    try:
        best, best_run = find_max_rate(bench, window, log, bisections=1 if opts.short else 3)
        out["node_max_rate_hz"] = best
        lat = best_run.latencies_ms if best_run is not None else np.array([math.nan])
        out["node_latency_at_max_rate_ms_p50"] = float(np.nanpercentile(lat, 50))
        out["node_latency_at_max_rate_ms_p99"] = float(np.nanpercentile(lat, 99))
        out["node_cpu_ms_per_cycle"] = best_run.node_cpu_ms_per_cycle if best_run is not None else math.nan
        out["bench_cpu_ms_per_cycle"] = best_run.bench_cpu_ms_per_cycle if best_run is not None else math.nan
    finally:
        bench.close()
    # memory and latency at 500 Hz on a fresh node
    bench = _NodeBench(params_file, params, log)
    try:
        warm = 2.0 if opts.short else 5.0
        bench.run(LATENCY_RATE_HZ, warm, warmup_s=0.5, drain_s=0.5)
        rss0 = _rss_mb(bench.pid)
        samples: list[float] = []

        def tick(elapsed: float) -> None:
            if int(elapsed) % 10 == 0:
                samples.append(_rss_mb(bench.pid))
            if int(elapsed) % 60 == 0 and elapsed >= 60:
                log(f"  500 Hz run: {elapsed:.0f} s, VmRSS {samples[-1]:.1f} MB")

        r = bench.run(LATENCY_RATE_HZ, rss_duration, warmup_s=0.0, drain_s=0.5, on_tick=tick)
        rss1 = _rss_mb(bench.pid)
        with bench.client.lock:
            comp = list(bench.client.compute_ms)
        log(
            f"  node at 500 Hz for {rss_duration:.0f} s: sent {r.sent}, answered {r.answered}, dropped {r.dropped}, "
            f"unknown {r.unknown}, VmRSS {rss0:.1f} -> {rss1:.1f} MB"
        )
        out.update(
            {
                "node_latency_ms_p50": float(np.nanpercentile(r.latencies_ms, 50)),
                "node_latency_ms_p99": float(np.nanpercentile(r.latencies_ms, 99)),
                "node_compute_ms_mean": float(np.mean([c[0] for c in comp])) if comp else math.nan,
                "node_compute_ms_max": float(np.max([c[1] for c in comp])) if comp else math.nan,
                "node_rss_start_mb": rss0,
                "node_rss_mb": rss1,
                "node_rss_growth_mb": rss1 - rss0,
                "node_dropped_at_500hz": float(r.dropped),
                "node_sent_at_500hz": float(r.sent),
            }
        )
    finally:
        bench.close()
    return out


# --- report -------------------------------------------------------------------------------------

_ROWS: list[tuple[str, str, str]] = [
    ("step_us_p50", "RoverModel.step p50", "us"),
    ("step_us_p99", "RoverModel.step p99", "us"),
    ("step_kinematic_us_p50", "step, kinematic attitude, p50", "us"),
    ("batch_samples_per_s", "RoverModel.evaluate (all scenarios, 100 Hz)", "samples/s"),
    ("step_numpy_us_p50", "numpy path: step p50", "us"),
    ("step_numpy_over_step", "numpy path step / step (p50)", "x"),
    ("batch_one_thread_samples_per_s", "evaluate, numba on one thread", "samples/s"),
    ("batch_numpy_samples_per_s", "numpy path: evaluate", "samples/s"),
    ("batch_over_numpy", "evaluate / numpy path evaluate", "x"),
    ("reference_over_step", "reference recursion / whole step (p50)", "x"),
    ("reference_us_per_sample", "reference recursion (Python loop) per sample", "us"),
    ("fastpath_us_per_sample", "fast path recursion, one sample", "us"),
    ("fastpath_batch_us_per_sample", "fast path recursion, batched, per sample", "us"),
    ("reference_over_fastpath", "reference / fast path (one sample)", "x"),
    ("reference_over_fastpath_batch", "reference / fast path (batched)", "x"),
    ("pinocchio_rnea_us", "pin.rnea (compiled floor)", "us"),
    ("fastpath_over_pinocchio", "fast path (one sample) / pin.rnea", "x"),
    ("evaluate_decode_cycles_per_s", "evaluate: decode the inputs alone (case04_test3)", "cycles/s"),
    ("evaluate_rosbags_decode_cycles_per_s", "evaluate: decode with rosbags (reference)", "cycles/s"),
    ("evaluate_no_bag_cycles_per_s", "evaluate --no-bag, batch, end to end", "cycles/s"),
    ("evaluate_cycles_per_s", "evaluate, batch, with the outputs bag", "cycles/s"),
    ("evaluate_cycle_by_cycle_cycles_per_s", "evaluate: per-cycle pipeline (today's path)", "cycles/s"),
    ("evaluate_no_bag_over_cycle_by_cycle", "evaluate --no-bag / per-cycle", "x"),
    ("evaluate_over_cycle_by_cycle", "evaluate (with bag) / per-cycle", "x"),
    ("evaluate_no_bag_time_over_decode", "evaluate --no-bag time / decode time", "x"),
    ("evaluate_no_bag_one_thread_cycles_per_s", "evaluate --no-bag, one core", "cycles/s"),
    ("rover_hour_100hz_s", "one rover-hour at 100 Hz, one core", "s"),
    ("rover_hour_500hz_s", "one rover-hour at 500 Hz, one core", "s"),
    ("fleet_jobs1_s", "fleet: 30 bags --no-bag, --jobs 1", "s"),
    ("fleet_jobs2_speedup", "fleet: --jobs 2 speedup", "x"),
    ("fleet_cluster2_speedup", "fleet: 2-worker Dask cluster speedup", "x"),
    ("node_max_rate_hz", "node max rate, zero drops", "Hz"),
    ("node_latency_at_max_rate_ms_p50", "node latency at max rate p50", "ms"),
    ("node_latency_ms_p50", "node latency at 500 Hz p50", "ms"),
    ("node_latency_ms_p99", "node latency at 500 Hz p99", "ms"),
    ("node_compute_ms_mean", "node compute per cycle (diagnostics) mean", "ms"),
    ("node_cpu_ms_per_cycle", "node CPU time per cycle at max rate", "ms"),
    ("node_dropped_at_500hz", "node cycles dropped at 500 Hz", ""),
    ("node_rss_mb", "node VmRSS after the 500 Hz run", "MB"),
    ("node_rss_growth_mb", "node VmRSS growth over the run", "MB"),
]


def table(results: dict[str, Any]) -> str:
    """The figures with their targets as a text table."""
    lines = [f"{'figure':50s} {'value':>12s} {'unit':10s} target"]
    for key, label, unit in _ROWS:
        v = results.get(key, math.nan)
        target = ""
        if key in TARGETS:
            op, goal = TARGETS[key]
            ok = (v <= goal) if op == "<=" else (v >= goal)
            target = f"{op} {goal:g}  {'met' if ok else 'MISSED'}"
        lines.append(f"{label:50s} {v:12.4g} {unit:10s} {target}")
    m = results.get("machine", {})
    lines.append(
        f"machine: {m.get('cpu_model')}, {m.get('cores')} cores, Python {m.get('python')}, "
        f"numpy {m.get('numpy')}, load {m.get('loadavg_start')}"
    )
    return "\n".join(lines)


def run(opts: BenchOptions, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Every figure; writes opts.json if set. Raises BenchError."""
    from rover_stability.model.rover_model import RoverModel
    from rover_stability.model.rover_parameters import load_params

    t_start = time.monotonic()
    from rover_stability.ros import dds_environment

    dds_environment.apply(domain=choose_domain(opts.domain_id))
    results: dict[str, Any] = {"short": opts.short, "machine": machine_facts()}
    params = load_params()
    model = RoverModel(params, "physical")
    log("model: step ...")
    samples, rate = step_samples(params)
    results["step_rate_hz"] = rate
    results.update(bench_step(model, samples))
    results["machine"]["model_backend"] = model.backend
    log("model: batch ...")
    results.update(bench_batch(model, params))
    results["batch_threads"] = float(_numba_threads(model))
    log("model: the numpy path and one thread, for reference ...")
    results.update(bench_backends(params, samples, results["step_us_p50"], results["batch_samples_per_s"]))
    log("model: reference recursion and Pinocchio ...")
    results.update(bench_reference(model, params, samples, 300 if opts.short else 2000))
    results.update(bench_pinocchio(params, results["fastpath_us_per_sample"]))
    results["reference_over_step"] = results["reference_us_per_sample"] / results["step_us_p50"]
    if opts.evaluate:
        from rover_stability.tools.bench_evaluate import bench_evaluate

        results.update(bench_evaluate(log))
    else:
        results.update({k: math.nan for k in EVALUATE_KEYS})
    if opts.fleet:
        from rover_stability.tools.bench_evaluate import bench_fleet

        results.update(bench_fleet(log))
    if opts.node:
        results.update(bench_node(opts, params, log))
    else:
        results.update({k: math.nan for k in NUMERIC_KEYS if k.startswith("node_")})
    results["machine"]["loadavg_end"] = list(os.getloadavg())
    results["elapsed_s"] = time.monotonic() - t_start
    if opts.json is not None:
        Path(opts.json).write_text(json.dumps(_json_safe(results), indent=2, sort_keys=True, allow_nan=False) + "\n")
    return results


def _numba_threads(model: Any) -> int:
    """numba's thread count for the parallel batch (1 on the numpy backend)."""
    if model.backend != "numba":
        return 1
    import numba

    return int(numba.get_num_threads())


def _json_safe(x: Any) -> Any:
    """NaN/inf -> None (strict JSON), recursively."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
