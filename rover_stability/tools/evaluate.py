"""Offline evaluation of an input bag (no DDS): ``rover-stability evaluate BAG --out DIR``.

The bag's /joint_states, /imu/data and /terrain (bagio.read_inputs) become pipeline messages in
stamp order, :meth:`StabilityPipeline.run_messages` runs them with the node's configuration
(config/stability_monitor.yaml through the node's own parameter validation,
ros/parameters.settings_from_values; ``convention`` overridable), and DIR receives

* ``DIR/outputs``: an MCAP rosbag2 bag with the node's output topics and types
  (outputs.OUTPUT_TOPICS; the same fields as the node publishes, outputs.cycle_fields; header
  stamps = the joint-state stamps; log time = header stamp; the node's offered QoS);
* ``DIR/outputs.csv``: the results table of docs/CONTRACT.md (results.write_csv) with the
  appended columns fasm_min, ssm_min, nesm_min, dsm_min (the peer criteria's minima,
  CycleResult.criteria) and time_to_tip (CycleResult.time_to_tip; empty on a known row = no
  crossing predicted, +inf in memory); t = s since the bag's first stamp, from the integer ns
  stamps.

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
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rover_stability.bag import bag_io as bagio
from rover_stability.results import messages as outputs

if TYPE_CHECKING:
    from rover_stability.pipeline.cycle_result import CycleResult
    from rover_stability.pipeline.monitor_settings import NodeSettings
    from rover_stability.results.table import ResultTable

@dataclass
class Evaluation:
    """An evaluated bag: its inputs, one CycleResult per joint state and the results table."""

    inputs: bagio.InputBag
    settings: NodeSettings
    cycles: list[CycleResult]
    stamps_ns: list[int]
    elapsed: float

    @property
    def convention(self) -> str:
        return str(self.settings["convention"])

    def levels(self) -> Counter:
        return Counter(c.level_name for c in self.cycles)

    def table(self) -> ResultTable:
        """The results table (results.table_from_cycles, with t from the integer ns stamps)."""
        from rover_stability.results.table import table_from_cycles

        first = self.inputs.first_stamp_ns
        return table_from_cycles(self.cycles, t0_ns=first, optional=criteria_columns(self.cycles))

    def output_messages(self) -> list[tuple[str, int, dict[str, Any]]]:
        """(OUTPUT_TOPICS key, stamp ns, fields) of every output message, in publish order."""
        s = self.settings
        items = []
        for cycle, ns in zip(self.cycles, self.stamps_ns):
            for key, fields in outputs.cycle_fields(cycle, ns, self.convention, s.joint_names, s["frame_id"],
                                                    s.pipeline.criterion_name):
                items.append((key, ns, fields))
        return items


def criteria_columns(cycles: list[CycleResult]) -> dict[str, Any]:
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


def run_bag(bag: Path, convention: str | None = None, params_file: Path | None = None,
            overrides: Mapping[str, Any] | None = None) -> Evaluation:
    """Read a bag and run the pipeline over it (nothing written)."""
    from rover_stability.pipeline.monitor_settings import input_topics, node_settings
    from rover_stability.pipeline.stability_pipeline import StabilityPipeline

    ov = dict(overrides or {})
    if convention is not None:
        ov["convention"] = convention
    settings = node_settings(params_file, ov)
    # /terrain is needed unless the support plane may stand in for it (terrain_source)
    required = (("joint_states",) + (() if settings.pipeline.support_plane_possible else ("terrain",))
                + (("imu",) if settings.pipeline.imu_required else ()))
    inputs = bagio.read_inputs(bag, topics=input_topics(settings), required=required)
    start = time.perf_counter()
    cycles = StabilityPipeline(settings.rover, settings.pipeline).run_messages(inputs.pipeline_messages())
    elapsed = time.perf_counter() - start
    stamps = inputs.joint_stamps_ns()
    if len(cycles) != len(stamps):  # run_messages gives one result per joint state
        raise RuntimeError(f"pipeline gave {len(cycles)} cycles for {len(stamps)} joint states")
    return Evaluation(inputs=inputs, settings=settings, cycles=cycles, stamps_ns=stamps, elapsed=elapsed)


def write_outputs(ev: Evaluation, out: Path) -> dict[str, int]:
    """Write DIR/outputs and DIR/outputs.csv into the new directory `out` (staged, renamed at
    the end). Returns the message count per output topic key."""
    from rover_stability.bag.typestore import typestore
    from rover_stability.results.table import CSV_NAME, OUTPUT_BAG_NAME, write_csv

    store = typestore()
    depth = int(ev.settings["output_depth"])
    topics = [(key, topic, msgtype, outputs.offered_qos(key, depth))
              for key, (topic, msgtype) in outputs.OUTPUT_TOPICS.items()]
    custom = {"rover_stability.source_bag": str(ev.inputs.path), "rover_stability.convention": ev.convention,
              "rover_stability.producer": "rover-stability evaluate"}
    msgs = ((key, ns, outputs.to_rosbags(store, outputs.OUTPUT_TOPICS[key][1], fields))
            for key, ns, fields in ev.output_messages())
    with bagio.StagedOutput(Path(out)) as staged:
        staged.staging.mkdir()
        counts = bagio.write_bag(staged.staging / OUTPUT_BAG_NAME, topics, msgs, store, custom)
        write_csv(ev.table(), staged.staging / CSV_NAME)
        staged.commit()
    return counts


def evaluate_bag(bag: Path, out: Path, convention: str | None = None, params_file: Path | None = None,
                 overrides: Mapping[str, Any] | None = None) -> tuple[Evaluation, dict[str, int]]:
    """Evaluate `bag` into the new directory `out` (see the module docstring). Raises
    bagio.BagError (bad bag, or `out` exists) or ValueError (bad parameters)."""
    bagio.check_new_output(Path(out))
    ev = run_bag(bag, convention, params_file, overrides)
    return ev, write_outputs(ev, out)
