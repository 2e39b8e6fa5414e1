"""The offline evaluation's figures for ``rover-stability bench`` (same run, one bag), and the
fleet scaling (``bench --fleet``).

Evaluate (bag :data:`EVALUATE_BAG`, Example 1: 4 001 cycles at 20 Hz; each figure the best of
:data:`REPEATS` runs after one warm-up, cycles per second of wall time):

* ``evaluate_decode_cycles_per_s``: reading and decoding the three input topics alone
  (bag_io.read_input_arrays); ``evaluate_rosbags_decode_cycles_per_s``: the same with rosbags'
  generic deserializer (bag_io.read_inputs), for reference;
* ``evaluate_no_bag_cycles_per_s``: ``evaluate --no-bag`` end to end (evaluate_bag: settings,
  decode, batch pipeline, results table, CSV written and renamed into place);
* ``evaluate_cycles_per_s``: the same with the outputs bag (seven topics, written column-wise:
  bag/cdr_columns.py, bag/bulk_writer.py);
* ``evaluate_cycle_by_cycle_cycles_per_s``: today's path, StabilityPipeline.run_messages over the
  same decoded messages (the pipeline alone, as ``evaluate`` reported it: 1 808 cycles/s when
  the issue was filed); ``evaluate_cycle_by_cycle_end_to_end_cycles_per_s``: evaluate_bag with
  method="cycle", --no-bag;
* ratios: ``evaluate_no_bag_over_cycle_by_cycle``, ``evaluate_over_cycle_by_cycle`` (the 10x
  target), ``evaluate_no_bag_time_over_decode`` (end-to-end time / decode time; target <= 2);
* where --no-bag's time goes (ms, each part alone, best of REPEATS): ``evaluate_part_settings_ms``
  (node_settings), ``evaluate_part_decode_ms`` (as above), ``evaluate_part_batch_ms``
  (pipeline.batch.run_batch on the decoded arrays) and of it ``evaluate_part_model_ms`` (the one
  batch model call), ``evaluate_part_table_ms`` (the results table), ``evaluate_part_csv_ms``
  (results.write_csv);
* ``evaluate_no_bag_one_thread_cycles_per_s``: --no-bag with numba on one thread (one core);
  ``rover_hour_100hz_s``, ``rover_hour_500hz_s``: what one rover-hour costs on one core at that
  rate (3.6e5 and 1.8e6 cycles at that speed).

``--short``: the same figures on the first :data:`SHORT_BAG_S` s of the same scenario (601
cycles at 20 Hz: still above the parallel kernel's 512 samples), generated into a temporary
bag by bag.thesis_bags.generate_bags, one warm-up run of ``evaluate --no-bag`` and then each
figure the best of :data:`SHORT_REPEATS` runs (no warm-up per figure; the two cycle-by-cycle
figures once): one run of ~12 ms is mostly the scheduler's noise on a shared machine, five cost
~0.3 s.

Fleet (``--fleet``; the 30 thesis bags, --no-bag): ``fleet_bags``, ``fleet_cycles``, wall time
``fleet_jobs1_s``, ``fleet_jobs2_s`` (two processes) and ``fleet_cluster2_s`` (a real Dask
scheduler and two one-thread workers on 127.0.0.1, started before the timing), and
``fleet_jobs2_speedup``, ``fleet_cluster2_speedup`` over --jobs 1.
"""
from __future__ import annotations

import math
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

EVALUATE_BAG = "case04_test3"
REPEATS = 3
#: --short: each figure the best of this many runs (those the full run times once: once).
SHORT_REPEATS = 5
#: --short: the first SHORT_BAG_S seconds of EVALUATE_BAG's scenario.
SHORT_BAG_S = 30.0

EVALUATE_KEYS: tuple[str, ...] = (
    "evaluate_cycles", "evaluate_decode_cycles_per_s", "evaluate_rosbags_decode_cycles_per_s",
    "evaluate_no_bag_cycles_per_s", "evaluate_cycles_per_s", "evaluate_cycle_by_cycle_cycles_per_s",
    "evaluate_cycle_by_cycle_end_to_end_cycles_per_s", "evaluate_no_bag_over_cycle_by_cycle",
    "evaluate_over_cycle_by_cycle", "evaluate_no_bag_time_over_decode",
    "evaluate_no_bag_one_thread_cycles_per_s", "rover_hour_100hz_s", "rover_hour_500hz_s",
    "evaluate_part_settings_ms", "evaluate_part_decode_ms", "evaluate_part_batch_ms", "evaluate_part_model_ms",
    "evaluate_part_table_ms", "evaluate_part_csv_ms",
)
FLEET_KEYS: tuple[str, ...] = (
    "fleet_bags", "fleet_cycles", "fleet_jobs1_s", "fleet_jobs2_s", "fleet_cluster2_s",
    "fleet_jobs2_speedup", "fleet_cluster2_speedup",
)


def thesis_bags() -> Path:
    from rover_stability import repo_root, share_dir

    root = repo_root()
    for base in ([root] if root is not None else []) + [Path.cwd(), share_dir()]:
        if (base / "bags" / "thesis").is_dir():
            return base / "bags" / "thesis"
    raise FileNotFoundError("bags/thesis not found (run the benchmark in a clone: its bags/thesis)")


def _best(fn: Callable[[], Any], repeats: int = REPEATS, warmup: bool = True) -> float:
    if warmup:
        fn()                                                 # warm-up (imports, kernels, caches)
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def short_bag(folder: Path) -> Path:
    """The first SHORT_BAG_S s of EVALUATE_BAG's scenario as an input bag in `folder` (new)."""
    from rover_stability.bag.thesis_bags import DEFAULT_RATE_HZ, generate_bags

    generate_bags(folder, rate_hz=DEFAULT_RATE_HZ, names=[EVALUATE_BAG], end=SHORT_BAG_S)
    return folder / EVALUATE_BAG


def bench_evaluate_short(log: Callable[[str], None] = print) -> dict[str, float]:
    """bench_evaluate on :func:`short_bag` (a temporary folder), each figure the best of
    SHORT_REPEATS runs (--short)."""
    with tempfile.TemporaryDirectory(prefix="rover_stability_bench_short_") as folder:
        return bench_evaluate(log, bag=short_bag(Path(folder) / "bags"), short=True)


def bench_evaluate(log: Callable[[str], None] = print, *, bag: Path | None = None,
                   short: bool = False) -> dict[str, float]:
    """The evaluate figures on `bag` (default: EVALUATE_BAG of bags/thesis); short: one warm-up
    run of evaluate --no-bag, then each figure the best of SHORT_REPEATS runs without warm-up."""
    from rover_stability.bag import bag_io
    from rover_stability.pipeline.monitor_settings import input_topics, node_settings
    from rover_stability.pipeline.stability_pipeline import StabilityPipeline
    from rover_stability.tools.evaluate import evaluate_bag

    bag = thesis_bags() / EVALUATE_BAG if bag is None else Path(bag)
    settings = node_settings()
    topics = input_topics(settings)
    arrays = bag_io.read_input_arrays(bag, topics=topics)
    n = len(arrays.joint_stamps_ns())
    out: dict[str, float] = {"evaluate_cycles": float(n)}
    tmp = Path(tempfile.mkdtemp(prefix="rover_stability_bench_"))
    counter = iter(range(10**6))
    best: Callable[..., float] = ((lambda fn, repeats=REPEATS: _best(fn, SHORT_REPEATS if repeats > 1 else 1,
                                                                  warmup=False)) if short else _best)
    try:
        def evaluate(**kw: Any) -> None:
            evaluate_bag(bag, tmp / f"run{next(counter)}", **kw)

        log(f"evaluate: decode, batch and cycle by cycle on {bag.name} ({n} cycles) ...")
        if short:
            evaluate(no_bag=True)                            # the one warm-up
        decode = best(lambda: bag_io.read_input_arrays(bag, topics=topics))
        rosbags = best(lambda: bag_io.read_inputs(bag, topics=topics), repeats=1)
        no_bag = best(lambda: evaluate(no_bag=True))
        parts = _no_bag_parts(bag, arrays, settings, tmp, best)
        log("evaluate --no-bag, its parts alone (ms): " + ", ".join(f"{k} {v:.1f}" for k, v in parts.items()))
        with_bag = best(lambda: evaluate())
        messages = arrays.pipeline_messages()
        cycle = best(lambda: StabilityPipeline(settings.rover, settings.pipeline).run_messages(messages), repeats=1)
        cycle_e2e = best(lambda: evaluate(no_bag=True, method="cycle"), repeats=1)
        one = math.nan
        try:
            import numba

            threads = numba.get_num_threads()
            numba.set_num_threads(1)
            try:
                one = best(lambda: evaluate(no_bag=True))
            finally:
                numba.set_num_threads(threads)
        except ImportError:
            pass
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out.update({
        "evaluate_decode_cycles_per_s": n / decode, "evaluate_rosbags_decode_cycles_per_s": n / rosbags,
        "evaluate_no_bag_cycles_per_s": n / no_bag, "evaluate_cycles_per_s": n / with_bag,
        "evaluate_cycle_by_cycle_cycles_per_s": n / cycle,
        "evaluate_cycle_by_cycle_end_to_end_cycles_per_s": n / cycle_e2e,
        "evaluate_no_bag_over_cycle_by_cycle": cycle / no_bag, "evaluate_over_cycle_by_cycle": cycle / with_bag,
        "evaluate_no_bag_time_over_decode": no_bag / decode,
        "evaluate_no_bag_one_thread_cycles_per_s": n / one,
        "rover_hour_100hz_s": 3600 * 100 * one / n, "rover_hour_500hz_s": 3600 * 500 * one / n,
    })
    out.update({f"evaluate_part_{k}_ms": v for k, v in parts.items()})
    return out


def _no_bag_parts(bag: Path, arrays: Any, settings: Any, tmp: Path,
                  best: Callable[..., float] = _best) -> dict[str, float]:
    """Each part of evaluate --no-bag alone (ms, best of REPEATS; --short: of SHORT_REPEATS): settings,
    decode, batch (and the model call inside it), table, csv."""
    from rover_stability.bag import bag_io
    from rover_stability.model.rover_model import RoverModel
    from rover_stability.pipeline.batch import run_batch
    from rover_stability.pipeline.monitor_settings import input_topics, node_settings
    from rover_stability.results.table import write_csv
    from rover_stability.tools.evaluate import Evaluation

    c = settings.pipeline
    model = RoverModel(settings.rover, c.convention, backend=c.model_backend)
    batch = run_batch(arrays, settings.rover, c, model)
    ev = Evaluation(inputs=arrays, settings=settings, cycles=[], stamps_ns=[], elapsed=0.0, batch=batch,
                    method="batch")
    table = ev.table()
    topics = input_topics(settings)
    return {"settings": 1e3 * best(node_settings),
            "decode": 1e3 * best(lambda: bag_io.read_input_arrays(bag, topics=topics)),
            "batch": 1e3 * best(lambda: run_batch(arrays, settings.rover, c, model)),
            "model": 1e3 * best(lambda: model.evaluate(batch.model_input)),
            "table": 1e3 * best(ev.table),
            "csv": 1e3 * best(lambda: write_csv(table, tmp / "parts.csv"))}


def bench_fleet(log: Callable[[str], None] = print) -> dict[str, float]:
    from rover_stability.tools.dask_cluster import local_cluster
    from rover_stability.tools.fleet import FleetOptions, collect_bags, evaluate_fleet

    bags = collect_bags([thesis_bags()])
    opts = FleetOptions(no_bag=True)
    tmp = Path(tempfile.mkdtemp(prefix="rover_stability_fleet_bench_"))
    out: dict[str, float] = {"fleet_bags": float(len(bags))}
    try:
        def run(name: str, **kw: Any) -> float:
            start = time.perf_counter()
            result = evaluate_fleet(bags, tmp / name, options=opts, **kw)
            elapsed = time.perf_counter() - start
            if result.failed:
                raise RuntimeError(f"fleet bench: {len(result.failed)} bags failed: {result.failed[0]['error']}")
            out["fleet_cycles"] = float(result.cycles)
            return elapsed

        log(f"fleet: {len(bags)} bags with --jobs 1 ...")
        out["fleet_jobs1_s"] = run("jobs1", jobs=1)
        log("fleet: --jobs 2 ...")
        out["fleet_jobs2_s"] = run("jobs2", jobs=2)
        log("fleet: a dask scheduler and two workers on 127.0.0.1 ...")
        with local_cluster(workers=2, threads=1, folder=tmp / "cluster") as address:
            out["fleet_cluster2_s"] = run("cluster2", scheduler=address)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out["fleet_jobs2_speedup"] = out["fleet_jobs1_s"] / out["fleet_jobs2_s"]
    out["fleet_cluster2_speedup"] = out["fleet_jobs1_s"] / out["fleet_cluster2_s"]
    return out
