"""The node's figures: ``stability_monitor`` started as a child process with its params file,
over real DDS on localhost in the run's own ROS_DOMAIN_ID; this process publishes /joint_states,
/imu/data and /terrain and receives /stability/margin and /diagnostics. Max rate without drops,
latency, CPU per cycle, memory. Keys: :data:`NODE_KEYS` (defined in the package docstring);
windows: :data:`FULL` / :data:`SHORT`. The one module of the benchmark that imports rclpy (inside
the functions that need it)."""
from __future__ import annotations

import math
import os
import struct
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
from rover_stability.tools.bench.options import BenchError

NODE_KEYS: tuple[str, ...] = (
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
    "node_pss_mb",
    "node_uss_mb",
    "node_rss_start_mb",
    "node_rss_growth_mb",
    "node_rss_duration_s",
    "node_dropped_at_500hz",
    "node_sent_at_500hz",
)
LATENCY_RATE_HZ = 500.0
#: The node's margin topic (outputs.OUTPUT_TOPICS) and the standard /diagnostics topic (ros/node.OUTPUT_TOPICS).
_MARGIN_TOPIC = OUTPUT_TOPICS[MARGIN_KEY][0]
_DIAGNOSTICS_TOPIC = "/diagnostics"
#: Scenario published to the node (sinusoidal surface, four wheels), its loop length (s).
NODE_SCENARIO = (9, 1)
NODE_LOOP_S = 4.0


@dataclass(frozen=True)
class NodeSampling:
    """The windows of the node figures.

    handshake_s: first publish at start_hz until the node answers, then this long more (not
    counted; None: no such warm-up, each probe's own warm-up covers the node's start);
    rate_window_s: the counted window of each rate probe; probe_warmup_s: published before it
    (not counted); drain_s: waited after it for the last margins; settle_s: between probes (a
    backlog drains); start_hz: the first probe; doublings: at most this many doublings after a
    clean probe (None: until a probe fails or 4 kHz); bisections: between the last clean and the
    first failing rate; halvings: when the first probe fails, halve it up to this many times
    (so the latency at the max rate exists); rss_warmup_s: the 500 Hz warm-up before the memory
    run (its first 0.5 s at most uncounted; drains: 0.5 s at most); rss_duration_s: the 500 Hz
    memory and latency run; fresh_node_for_rss: that run on a
    newly started node (else on the rate search's)."""

    handshake_s: Optional[float]
    rate_window_s: float
    probe_warmup_s: float
    drain_s: float
    settle_s: float
    start_hz: float
    doublings: Optional[int]
    bisections: int
    halvings: int
    rss_warmup_s: float
    rss_duration_s: float
    fresh_node_for_rss: bool


#: The full run: 30 s windows, doubling from 125 Hz then three bisections, 10 minutes at 500 Hz
#: on a fresh node.
FULL = NodeSampling(handshake_s=None, rate_window_s=30.0, probe_warmup_s=1.0, drain_s=1.5, settle_s=1.0,
                    start_hz=125.0, doublings=None, bisections=3, halvings=0, rss_warmup_s=5.0, rss_duration_s=600.0,
                    fresh_node_for_rss=True)
#: --short: a handshake (publish until the node answers), 0.5 s windows upward from 250 Hz (250,
#: 500, 1 000, 2 000, 4 000 Hz until a rate drops cycles; no bisection; halved up to three times
#: if 250 Hz drops), then 1.5 s at 500 Hz on the same node.
SHORT = NodeSampling(handshake_s=0.3, rate_window_s=0.5, probe_warmup_s=0.15, drain_s=0.25, settle_s=0.15,
                     start_hz=250.0, doublings=None, bisections=0, halvings=3, rss_warmup_s=0.25, rss_duration_s=1.5,
                     fresh_node_for_rss=False)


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


def _smaps_mb(pid: int) -> tuple[float, float]:
    """(PSS, USS) of process pid in MB from /proc/<pid>/smaps_rollup: PSS = Pss (shared pages
    divided among their users), USS = Private_Clean + Private_Dirty + Private_Hugetlb (the pages
    only this process maps: what ending it frees)."""
    kb: dict[str, int] = {}
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines()[1:]:
        name, _, rest = line.partition(":")
        parts = rest.split()
        if parts and parts[0].isdigit():
            kb[name.strip()] = int(parts[0])
    if "Pss" not in kb:
        raise BenchError(f"no Pss in /proc/{pid}/smaps_rollup")
    uss = kb.get("Private_Clean", 0) + kb.get("Private_Dirty", 0) + kb.get("Private_Hugetlb", 0)
    return kb["Pss"] / 1024.0, uss / 1024.0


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


def start_node(params_file: Path) -> Any:
    """A stability_monitor child process started with params_file (ros.node_process.NodeProcess;
    it inherits this process's DDS environment): start it early, it loads for a few seconds."""
    from rover_stability.ros.node_process import NodeProcess

    return NodeProcess(params_file).start()


def params_file_or_default(params_file: Optional[Path]) -> Path:
    from rover_stability.pipeline.monitor_settings import default_params_file

    return Path(params_file) if params_file is not None else default_params_file()


class _NodeBench:
    """A started node plus the client; `run(rate, seconds)` publishes and counts."""

    def __init__(self, params_file: Path, params: Any, log: Callable[[str], None], node: Any = None) -> None:
        """node: a NodeProcess already started with params_file (start_node), else one is started."""
        from rover_stability.pipeline.monitor_settings import SPECS, params_file_values

        self.node = node if node is not None else start_node(params_file)
        try:
            names = ("joint_states_topic", "imu_topic", "terrain_topic", "input_reliability", "input_depth")
            self.settings = {s.name: s.default for s in SPECS if s.name in names}  # the node's defaults
            self.settings.update({k: v for k, v in params_file_values(params_file).items() if k in self.settings})
            self.params = params
            self.log = log
            self.client = _Client(self.settings)
        except BaseException:
            self.node.close()
            raise
        self.k = 0  # message index of the scenario loop
        self.stamp_ns = 1_800_000_000 * 1_000_000_000  # increases by 1/rate per step, across runs
        self._inputs: dict[float, _Inputs] = {}
        try:
            self._wait_matched()
        except BaseException:
            self.close()
            raise

    def _wait_matched(self) -> None:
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

    def warm_up(self, rate_hz: float, after_s: float, timeout_s: float = 60.0) -> None:
        """Publish at rate_hz until the node has answered a joint state (its kernels loaded, its
        executor spinning), then after_s more; nothing is counted."""
        inputs = self.inputs(rate_hz)
        pubs = self.client.pubs
        start = time.monotonic()
        answered_at: Optional[float] = None
        while answered_at is None or time.monotonic() - answered_at < after_s:
            k, stamp = self.k, self.stamp_ns
            self.k += 1
            self.stamp_ns += inputs.period_ns
            for kind in ("imu", "terrain", "joint_states"):
                pubs[kind].publish(inputs.stamped(kind, k, stamp))
            if answered_at is None:
                with self.client.lock:
                    if self.client.received:
                        answered_at = time.monotonic()
                if not self.node.alive():
                    raise BenchError(
                        f"stability_monitor exited with code {self.node.returncode()}:\n{self.node.log_tail()}"
                    )
                if time.monotonic() - start > timeout_s:
                    raise BenchError(f"stability_monitor answered no joint state within {timeout_s:g} s:\n"
                                     f"{self.node.log_tail()}")
            time.sleep(1.0 / rate_hz)
        time.sleep(0.2)
        with self.client.lock:
            self.client.received.clear()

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
    bench: _NodeBench, sampling: NodeSampling, log: Callable[[str], None], limit_hz: float = 4000.0
) -> tuple[float, Optional[_RunResult]]:
    """The highest rate with a clean run of sampling.rate_window_s: double from sampling.start_hz
    until a run drops a cycle (at most sampling.doublings times), then bisect between the last
    clean and the first failing rate; when the first probe fails, halve it first."""

    def attempt(rate: float) -> _RunResult:
        r = bench.run(rate, sampling.rate_window_s, warmup_s=sampling.probe_warmup_s, drain_s=sampling.drain_s)
        log(
            f"  node at {rate:7.1f} Hz: sent {r.sent}, answered {r.answered}, dropped {r.dropped}, "
            f"unknown {r.unknown}, achieved {r.achieved_hz:.1f} Hz, latency p50 "
            f"{np.nanpercentile(r.latencies_ms, 50):.2f} ms, CPU per cycle: node {r.node_cpu_ms_per_cycle:.2f} ms, "
            f"bench {r.bench_cpu_ms_per_cycle:.2f} ms -> {'ok' if r.clean else 'FAIL'}"
        )
        time.sleep(sampling.settle_s)  # let a backlog drain
        return r

    best, best_run, fail = 0.0, None, None
    rate = sampling.start_hz
    for _ in range(sampling.halvings + 1):  # the first probe, halved while it fails
        r = attempt(rate)
        if r.clean:
            best, best_run = rate, r
            break
        fail = rate
        rate /= 2.0
    if best_run is not None and fail is None:
        doublings, rate = 0, 2.0 * best
        while rate <= limit_hz and (sampling.doublings is None or doublings < sampling.doublings):
            r = attempt(rate)
            doublings += 1
            if not r.clean:
                fail = rate
                break
            best, best_run = rate, r
            rate *= 2.0
    if fail is None:
        return best, best_run
    lo, hi = best, fail
    for _ in range(sampling.bisections):
        mid = round((lo + hi) / 2.0, 1)
        if mid <= 0.0 or hi - lo < 5.0:
            break
        r = attempt(mid)
        if r.clean:
            lo, best, best_run = mid, mid, r
        else:
            hi = mid
    return best, best_run


def bench_node(params_file: Path, params: Any, sampling: NodeSampling, log: Callable[[str], None] = print,
               node: Any = None) -> dict[str, float]:
    """The node figures (:data:`NODE_KEYS`); node: a NodeProcess already started with
    params_file (:func:`start_node`) for the rate search, else one is started."""
    out: dict[str, float] = {"node_rate_window_s": sampling.rate_window_s,
                             "node_rss_duration_s": sampling.rss_duration_s}
    log(f"node: {params_file}, domain {os.environ['ROS_DOMAIN_ID']}")
    bench = _NodeBench(params_file, params, log, node=node)
    try:
        if sampling.handshake_s is not None:
            bench.warm_up(sampling.start_hz, sampling.handshake_s)
        best, best_run = find_max_rate(bench, sampling, log)
        out["node_max_rate_hz"] = best
        lat = best_run.latencies_ms if best_run is not None else np.array([math.nan])
        out["node_latency_at_max_rate_ms_p50"] = float(np.nanpercentile(lat, 50))
        out["node_latency_at_max_rate_ms_p99"] = float(np.nanpercentile(lat, 99))
        out["node_cpu_ms_per_cycle"] = best_run.node_cpu_ms_per_cycle if best_run is not None else math.nan
        out["bench_cpu_ms_per_cycle"] = best_run.bench_cpu_ms_per_cycle if best_run is not None else math.nan
        if not sampling.fresh_node_for_rss:
            out.update(_memory_run(bench, sampling, log))
    finally:
        bench.close()
    if sampling.fresh_node_for_rss:
        # memory and latency at 500 Hz on a fresh node
        bench = _NodeBench(params_file, params, log)
        try:
            out.update(_memory_run(bench, sampling, log))
        finally:
            bench.close()
    return out


def _memory_run(bench: _NodeBench, sampling: NodeSampling, log: Callable[[str], None]) -> dict[str, float]:
    """VmRSS, latency and compute time over sampling.rss_duration_s at 500 Hz after a warm-up."""
    duration = sampling.rss_duration_s
    drain = min(0.5, sampling.drain_s)
    bench.run(LATENCY_RATE_HZ, sampling.rss_warmup_s, warmup_s=min(0.5, sampling.rss_warmup_s), drain_s=drain)
    rss0 = _rss_mb(bench.pid)
    samples: list[float] = []

    def tick(elapsed: float) -> None:
        if int(elapsed) % 10 == 0:
            samples.append(_rss_mb(bench.pid))
        if int(elapsed) % 60 == 0 and elapsed >= 60:
            log(f"  500 Hz run: {elapsed:.0f} s, VmRSS {samples[-1]:.1f} MB")

    r = bench.run(LATENCY_RATE_HZ, duration, warmup_s=0.0, drain_s=drain, on_tick=tick)
    rss1 = _rss_mb(bench.pid)
    pss1, uss1 = _smaps_mb(bench.pid)
    with bench.client.lock:
        comp = list(bench.client.compute_ms)
    log(
        f"  node at 500 Hz for {duration:g} s: sent {r.sent}, answered {r.answered}, dropped {r.dropped}, "
        f"unknown {r.unknown}, VmRSS {rss0:.1f} -> {rss1:.1f} MB (PSS {pss1:.1f} MB, USS {uss1:.1f} MB)"
    )
    return {
        "node_latency_ms_p50": float(np.nanpercentile(r.latencies_ms, 50)),
        "node_latency_ms_p99": float(np.nanpercentile(r.latencies_ms, 99)),
        "node_compute_ms_mean": float(np.mean([c[0] for c in comp])) if comp else math.nan,
        "node_compute_ms_max": float(np.max([c[1] for c in comp])) if comp else math.nan,
        "node_rss_start_mb": rss0,
        "node_rss_mb": rss1,
        "node_pss_mb": pss1,
        "node_uss_mb": uss1,
        "node_rss_growth_mb": rss1 - rss0,
        "node_dropped_at_500hz": float(r.dropped),
        "node_sent_at_500hz": float(r.sent),
    }
