"""Offline evaluation of an input bag (no DDS): ``rover-stability evaluate BAG --out DIR``.

The bag's /joint_states, /imu/data and /terrain (bagio.read_input_arrays: the fast column-wise
decode, same values as rosbags) become pipeline messages in
arrival order (log time, the order a node subscribed to the recording receives them:
bag_io.ARRIVAL_KINDS), :meth:`StabilityPipeline.run_messages` runs them with the node's configuration
(config/stability_monitor.yaml through the node's own parameter validation,
ros/parameters.settings_from_values; ``convention`` overridable), and DIR receives

* ``DIR/outputs``: an MCAP rosbag2 bag with the node's output topics and types
  (outputs.OUTPUT_TOPICS; the same fields as the node publishes, outputs.cycle_values; header
  stamps = the joint-state stamps; log time = header stamp; the node's offered QoS), written
  column-wise (results.message_columns -> bag.cdr_columns -> bag.bulk_writer: the bytes and the
  bag rosbags' Writer gives for the same messages);
* ``DIR/outputs.csv``: the results table of docs/CONTRACT.md (results.write_csv) with the
  appended columns fasm_min, ssm_min, nesm_min, dsm_min (the peer criteria's minima,
  CycleResult.criteria) and time_to_tip (CycleResult.time_to_tip; empty on a known row = no
  crossing predicted, +inf in memory); t = s since the bag's first stamp, from the integer ns
  stamps.

How: by default the batch evaluation (:mod:`rover_stability.pipeline.batch`: the estimators
vectorised, the model in one batch call, then the level monitor and time to tip in order), which
equals the per-cycle pipeline to 1e-9 (on every input, refused messages and jumps back in time
included: there is no fallback); ``method="cycle"`` runs StabilityPipeline.run_messages cycle by
cycle (the node's path, for comparison). ``no_bag``: only the CSV.

Model inputs with the default parameters: attitude from the IMU orientation (attitude_source
imu; the heading drops out), platform linear acceleration from the IMU specific force minus
gravity (acceleration_source imu), angular velocity from the IMU gyro, angular acceleration by
backward difference of it; joint accelerations by backward difference of the joint velocities,
low-passed with joint_accel_time_constant (0.02 s). The first joint state has no acceleration
yet, so the first cycle is UNKNOWN ("estimating joint accelerations").

DIR must not exist; it is built under a temporary name next to it and renamed at the end, so
an interrupted or failed run leaves no DIR.
"""
from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

from rover_stability.bag import bag_io as bagio
from rover_stability.results import messages as outputs

if TYPE_CHECKING:
    from rover_stability.pipeline.batch import BatchResult
    from rover_stability.pipeline.cycle_result import CycleResult
    from rover_stability.pipeline.monitor_settings import NodeSettings
    from rover_stability.results.message_columns import TopicColumns
    from rover_stability.results.table import ResultTable


@dataclass
class Evaluation:
    """An evaluated bag: its inputs, one CycleResult per joint state and the results table.

    elapsed: wall time of the pipeline (s); decode_elapsed: of reading and decoding the inputs;
    method: "batch" (pipeline.batch: ``batch`` holds the arrays, ``cycles`` are made from them
    on first use) or "cycle" (StabilityPipeline.run_messages, one cycle at a time)."""

    inputs: bagio.InputArrays
    settings: NodeSettings
    cycles: Sequence[CycleResult]
    stamps_ns: list[int]
    elapsed: float
    decode_elapsed: float = 0.0
    batch: Optional[BatchResult] = None
    method: str = "cycle"
    #: the results table carries the dmargin_d_<joint> columns (sensitivity_columns)
    sensitivity: bool = False

    @property
    def convention(self) -> str:
        return str(self.settings["convention"])

    def levels(self) -> Counter:
        if self.batch is not None:
            from rover_stability.model.margins import LEVEL_NAMES

            return Counter(LEVEL_NAMES[int(c)] for c in self.batch.level.tolist())
        return Counter(c.level_name for c in self.cycles)

    def table(self) -> ResultTable:
        """The results table (results.table_from_cycles, or table_from_known of the batch
        arrays: the same table; t from the integer ns stamps)."""
        from rover_stability.results.table import table_from_cycles, table_from_known

        first = self.inputs.first_stamp_ns
        if self.batch is not None:
            import numpy as np

            b = self.batch
            t = (np.asarray(b.stamp_ns, dtype=np.int64) - first) / 1e9
            return table_from_known(t, b.level, b.output, b.known, t0=first * 1e-9,
                                    optional={**batch_columns(b), **self.sensitivity_columns()})
        return table_from_cycles(self.cycles, t0_ns=first,
                                 optional={**criteria_columns(self.cycles), **self.sensitivity_columns()})

    def sensitivity_columns(self) -> dict[str, Any]:
        """The dmargin_d_<joint> columns (m/rad, advisor.sensitivity.margin_sensitivities of the
        known cycles, one batch; NaN elsewhere), or none without `sensitivity`."""
        if not self.sensitivity:
            return {}
        import numpy as np

        from rover_stability.advisor.sensitivity import margin_sensitivities
        from rover_stability.model.rover_model import RoverModel
        from rover_stability.results.table import SENSITIVITY_COLUMNS

        s = self.settings
        model = RoverModel(s.rover, self.convention, backend=s.pipeline.model_backend)
        n = len(self.stamps_ns)
        d = np.full((n, len(SENSITIVITY_COLUMNS)), np.nan)
        if self.batch is not None:
            if self.batch.known.size:
                d[self.batch.known] = margin_sensitivities(model, self.batch.model_input, self.batch.output).derivative
        else:
            for i, c in enumerate(self.cycles):
                if c.output is not None and c.model_input is not None:
                    d[i] = margin_sensitivities(model, c.model_input, c.output).derivative[0]
        return {name: d[:, j] for j, name in enumerate(SENSITIVITY_COLUMNS)}

    def output_settings(self) -> outputs.OutputSettings:
        s = self.settings
        return outputs.OutputSettings(self.convention, tuple(str(n) for n in s.joint_names),
                                      s.pipeline.criterion_name)

    def output_columns(self) -> dict[str, TopicColumns]:
        """OUTPUT_TOPICS key -> the columns of its messages (results.message_columns: from the
        batch arrays, or from the cycles through messages.cycle_values; the same values)."""
        from rover_stability.results.message_columns import columns_from_batch, columns_from_cycles

        frame_id = str(self.settings["frame_id"])
        if self.batch is not None:
            return columns_from_batch(self.batch, self.output_settings(), frame_id)
        return columns_from_cycles(self.cycles, self.stamps_ns, self.output_settings(), frame_id)


def criteria_columns(cycles: Sequence[CycleResult]) -> dict[str, Any]:
    """The results table's appended columns of pipeline cycles: fasm_min (N), ssm_min, nesm_min,
    dsm_min (m) from CycleResult.criteria, time_to_tip (s; +inf no crossing) and ax_min, ax_max,
    ay_min, ay_max (m/s^2) from CycleResult.envelope, NaN where the cycle has none (UNKNOWN)."""
    import numpy as np

    n = len(cycles)
    names = ("fasm_min", "ssm_min", "nesm_min", "dsm_min", "time_to_tip", "ax_min", "ax_max", "ay_min", "ay_max")
    cols = {name: np.full(n, np.nan) for name in names}
    for i, cycle in enumerate(cycles):
        env = getattr(cycle, "envelope", None)
        if env is not None and cycle.output is not None:
            cols["ax_min"][i], cols["ax_max"][i] = env.x.lo, env.x.hi
            cols["ay_min"][i], cols["ay_max"][i] = env.y.lo, env.y.hi
        peers = cycle.criteria
        if peers is not None:
            cols["fasm_min"][i] = peers.force_angle_min[0]
            cols["ssm_min"][i] = peers.static_margin_min[0]
            cols["nesm_min"][i] = peers.energy_margin_min[0]
            cols["dsm_min"][i] = peers.dynamic_margin_min[0]
        cols["time_to_tip"][i] = cycle.time_to_tip
    return cols


def batch_columns(batch: BatchResult) -> dict[str, Any]:
    """criteria_columns of a batch result (the same values, from its arrays)."""
    import numpy as np

    n = len(batch)
    cols = {name: np.full(n, np.nan) for name in ("fasm_min", "ssm_min", "nesm_min", "dsm_min")}
    p = batch.criteria
    for name, values in (("fasm_min", p.force_angle_min), ("ssm_min", p.static_margin_min),
                         ("nesm_min", p.energy_margin_min), ("dsm_min", p.dynamic_margin_min)):
        cols[name][batch.known] = values
    cols["time_to_tip"] = batch.time_to_tip.copy()
    for name in ("ax_min", "ax_max", "ay_min", "ay_max"):
        cols[name] = np.full(n, np.nan)
    if batch.envelopes is not None:
        for name in ("ax_min", "ax_max", "ay_min", "ay_max"):
            cols[name][batch.known] = getattr(batch.envelopes, name)
    return cols


class _LazyCycles(Sequence):
    """The CycleResults of a batch result, made on first access."""

    def __init__(self, batch: BatchResult) -> None:
        self._batch = batch
        self._cycles: Optional[list[CycleResult]] = None

    def _all(self) -> list[CycleResult]:
        if self._cycles is None:
            self._cycles = self._batch.cycles()
        return self._cycles

    def __len__(self) -> int:
        return len(self._batch)

    def __getitem__(self, i: Any) -> Any:
        return self._all()[i]

    def __iter__(self) -> Iterator[CycleResult]:
        return iter(self._all())


METHODS = ("batch", "cycle")


def run_bag(bag: Path, *, convention: str | None = None, params_file: Path | None = None,
            overrides: Mapping[str, Any] | None = None, method: str = "batch",
            sensitivity: bool = False) -> Evaluation:
    """Read a bag and run the pipeline over it (nothing written). method: "batch" (default:
    pipeline.batch over the whole recording, an elevation map and odometry included) or "cycle"
    (the per-cycle pipeline, StabilityPipeline.run_messages); the same results. sensitivity: the table gets the
    dmargin_d_<joint> columns (Evaluation.sensitivity_columns)."""
    from rover_stability.pipeline.batch import run_batch, run_timelines
    from rover_stability.pipeline.config import TerrainSource
    from rover_stability.pipeline.map_stage import MapInputs
    from rover_stability.pipeline.monitor_settings import SyncPolicy, input_topics, node_settings
    from rover_stability.pipeline.stability_pipeline import StabilityPipeline

    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    ov = dict(overrides or {})
    if convention is not None:
        ov["convention"] = convention
    settings = node_settings(params_file, ov)
    # /terrain is needed unless the support plane or the map may stand in for it (terrain_source)
    required = (("joint_states",) + (() if settings.pipeline.support_plane_possible
                                     or settings.pipeline.terrain_source == TerrainSource.GRID_MAP else ("terrain",))
                + (("imu",) if settings.pipeline.imu_required else ()))
    start = time.perf_counter()
    inputs = bagio.read_input_arrays(bag, topics=input_topics(settings), required=required)
    # an elevation map and odometry (terrain_source grid_map, or auto): pipeline/map_stage
    maps = (bagio.read_map_messages(bag, topics=input_topics(settings))
            if settings.pipeline.terrain_source in (TerrainSource.GRID_MAP, TerrainSource.AUTO) else MapInputs())
    if settings["sync_policy"] == SyncPolicy.STAMP:
        # a node under sync_policy stamp runs a joint state once its inputs have arrived
        # (pipeline/stamp_sync.py): its log time becomes that time, the order of work the node's
        inputs = inputs.held_by_stamp_sync(settings.pipeline, float(settings["sync_timeout"]), maps)
    decoded = time.perf_counter()
    # one cycle per joint state, in arrival order (log time: bag_io.ARRIVAL_KINDS), as the node
    stamps = inputs.joint_stamps_ns()
    if method == "batch":
        timelines = inputs.timelines(settings.pipeline.time_jump_tolerance)
        jumps = any(t.size and int(t.max()) > 0 for t in timelines.values())
        batch = (run_timelines(inputs, timelines, settings.rover, settings.pipeline, maps=maps,
                               map_timelines=inputs.map_timelines(timelines, maps)) if jumps
                 else run_batch(inputs, settings.rover, settings.pipeline, maps=maps))
        return Evaluation(inputs=inputs, settings=settings, cycles=_LazyCycles(batch), stamps_ns=stamps,
                          elapsed=time.perf_counter() - decoded, decode_elapsed=decoded - start,
                          batch=batch, method="batch", sensitivity=sensitivity)
    # every message in the order the node receives them (the pipeline finds the jumps itself)
    cycles = StabilityPipeline(settings.rover, settings.pipeline).run_messages(inputs.pipeline_messages(maps))
    elapsed = time.perf_counter() - decoded
    if len(cycles) != len(stamps):  # run_messages gives one result per joint state
        raise RuntimeError(f"pipeline gave {len(cycles)} cycles for {len(stamps)} joint states")
    return Evaluation(inputs=inputs, settings=settings, cycles=cycles, stamps_ns=stamps, elapsed=elapsed,
                      decode_elapsed=decoded - start, sensitivity=sensitivity)


def write_outputs_bag(ev: Evaluation, directory: Path, source: str | None = None) -> dict[str, int]:
    """directory/outputs: the output topics' messages of every cycle (see write_outputs), written
    column-wise: Evaluation.output_columns serialised by bag.cdr_columns (rosbags' CDR bytes),
    the bag by bag.bulk_writer (rosbags' Writer's bag), messages cycle by cycle in OUTPUT_TOPICS
    order, log time = header stamp."""
    from rover_stability.bag.bulk_writer import BulkTopic, write_bulk_bag
    from rover_stability.bag.cdr_columns import encode
    from rover_stability.bag.typestore import typestore
    from rover_stability.results.table import OUTPUT_BAG_NAME

    store = typestore()
    depth = int(ev.settings["output_depth"])
    columns = ev.output_columns()
    topics = []
    for key, (topic, msgtype) in outputs.OUTPUT_TOPICS.items():
        col = columns[key]
        topics.append(BulkTopic(topic, msgtype, outputs.offered_qos(key, depth),
                                encode(store, msgtype, col.fields, len(col)), col.stamp_ns, col.cycle))
    custom = {"rover_stability.source_bag": source or str(ev.inputs.path), "rover_stability.convention": ev.convention,
              "rover_stability.producer": "rover-stability evaluate"}
    counts = write_bulk_bag(directory / OUTPUT_BAG_NAME, topics, store, custom)
    return {key: counts[topic] for key, (topic, _) in outputs.OUTPUT_TOPICS.items()}


def write_outputs(ev: Evaluation, out: Path, *, no_bag: bool = False, source: str | None = None) -> dict[str, int]:
    """Write DIR/outputs and DIR/outputs.csv into the new directory `out` (staged, renamed at
    the end); with no_bag only DIR/outputs.csv. Returns the message count per output topic key
    (empty with no_bag). source: the input bag as recorded in the outputs bag's custom data
    (default: its path; a fleet worker that got a copy gives the original path)."""
    from rover_stability.results.table import CSV_NAME, write_csv

    with bagio.StagedOutput(Path(out)) as staged:
        staged.staging.mkdir()
        counts = {} if no_bag else write_outputs_bag(ev, staged.staging, source)
        write_csv(ev.table(), staged.staging / CSV_NAME)
        staged.commit()
    return counts


def evaluate_bag(bag: Path, out: Path, *, convention: str | None = None, params_file: Path | None = None,
                 overrides: Mapping[str, Any] | None = None, no_bag: bool = False,
                 source: str | None = None, method: str = "batch",
                 sensitivity: bool = False) -> tuple[Evaluation, dict[str, int]]:
    """Evaluate `bag` into the new directory `out` (see the module docstring; no_bag: the CSV
    only; method, sensitivity: run_bag's). Raises bagio.BagError (bad bag, or `out` exists) or
    ValueError (bad parameters)."""
    bagio.check_new_output(Path(out))
    ev = run_bag(bag, convention=convention, params_file=params_file, overrides=overrides, method=method,
                 sensitivity=sensitivity)
    return ev, write_outputs(ev, out, no_bag=no_bag, source=source)
