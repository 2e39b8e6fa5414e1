"""The node's one computation between decode and encode, ROS-free: decoded input columns in,
the cycles' output messages out (:meth:`PipelineEngine.run`).

Today it is the per-cycle pipeline behind a thin adapter, no payloads made: a decoded joint
state's columns go to the input stage as they are (its names, the decoder's tuple; its counted
positions and velocities as views: InputStage.on_joint_state), a decoded IMU or terrain sample
as the rows the input stage's compiled step takes (bag_io.imu_raw_rows, terrain_rows_of: the
same values as evaluate's payloads give), the stamps as ints from the two header columns; a
joint state runs :meth:`StabilityPipeline.cycle`
at its stamp, and each cycle's CycleResult becomes its messages' values
(results/messages.cycle_values: the one mapping, from which evaluate's output columns are made
too; for one cycle ~20 us, where its output columns, message_columns.columns_from_cycles, cost
~0.4 ms). The node calls only :meth:`PipelineEngine.run`
(and :meth:`outputs` for the UNKNOWN margins it makes itself) and hands the messages to
ros/conversions.OutputEncoder, so an engine with the same entry point replaces this class
without touching the node's edge or its publishing (an engine that gives output columns:
OutputEncoder.encode).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Optional

import numpy as np

from rover_stability.bag.bag_io import imu_raw_rows, terrain_rows_of
from rover_stability.pipeline.input_stage import MAP_KINDS, MessageKind
from rover_stability.pipeline.payloads import pipeline_message
from rover_stability.pipeline.stability_pipeline import StabilityPipeline
from rover_stability.pipeline.stamps import NS_PER_S
from rover_stability.results import messages as outputs

if TYPE_CHECKING:
    from rover_stability.bag.fast_decode import DecodedTopic
    from rover_stability.pipeline.cycle_result import CycleResult
    from rover_stability.pipeline.monitor_settings import NodeSettings


#: One output message: (outputs.OUTPUT_TOPICS key, header stamp ns, its MESSAGE_FIELDS values).
Message = tuple[str, int, tuple[Any, ...]]


@dataclass
class Refused:
    """An input the engine refused (bad values, a stamp that went backwards): kind, header
    stamp (ns), the reason. A joint state's "estimating ..." notes are not refusals."""

    kind: str
    stamp_ns: int
    reason: str


@dataclass
class EngineOutput:
    """What one :meth:`PipelineEngine.run` gives: the messages of the cycles run, in publish
    order ((outputs.OUTPUT_TOPICS key, header stamp ns, values of outputs.MESSAGE_FIELDS[key])),
    the cycles' results (for the node's diagnostics and markers), and the refused inputs."""

    messages: list[Message]
    results: list[CycleResult] = field(default_factory=list)
    refused: list[Refused] = field(default_factory=list)


_SEC, _NANOSEC = "header.stamp.sec", "header.stamp.nanosec"


def _stamps(decoded: DecodedTopic) -> list[int]:
    """The header stamps (ns) of decoded rows as Python ints: DecodedTopic.stamp_ns's values
    from the two header columns (one row, the node's usual case: two items, no int64 arrays)."""
    c = decoded.columns
    sec, nanosec = c[_SEC], c[_NANOSEC]
    if sec.shape[0] == 1:
        return [sec.item() * NS_PER_S + nanosec.item()]
    return [s * NS_PER_S + ns for s, ns in zip(sec.tolist(), nanosec.tolist())]


class PipelineEngine:
    """See the module docstring. settings: the node's (its rover, pipeline configuration and
    the output settings: convention, joint names, criterion)."""

    def __init__(self, settings: NodeSettings) -> None:
        self.pipeline = StabilityPipeline(settings.rover, settings.pipeline)
        self.output_settings = outputs.OutputSettings(str(settings["convention"]),
                                                      tuple(str(n) for n in settings.joint_names),
                                                      settings.pipeline.criterion_name)

    def run(self, inputs: Sequence[tuple[str, DecodedTopic]], *,
            cycle_at: Optional[Sequence[int]] = None, time_checked: bool = False) -> EngineOutput:
        """Feed `inputs` ((kind, decoded rows; a map kind's message) in arrival order); with cycle_at None every joint
        state runs a cycle at its stamp, else the joint states are only taken in and one cycle
        runs at each time of cycle_at (ns; the timer mode) after them. time_checked: the joint
        states' time-jump check was made when they arrived (:meth:`check_time`; the stamp sync's
        held joint states). Never raises on bad data (refused inputs are reported, their cycles
        UNKNOWN with the reason)."""
        p = self.pipeline
        results: list[CycleResult] = []
        refused: list[Refused] = []
        for kind, decoded in inputs:
            if kind in MAP_KINDS:                 # a rosbags message (conversions.InputDecoder)
                _kind, stamp, payload = pipeline_message(kind, decoded)
                take: Callable[..., str] = p.on_grid_map if kind == MessageKind.GRID_MAP else p.on_odometry
                problem = take(stamp, **payload)
                if problem:
                    refused.append(Refused(kind, stamp, problem))
                continue
            stamps = _stamps(decoded)
            if kind == MessageKind.JOINT_STATES:
                # the columns straight into the input stage (no payload dict): names (a tuple per
                # row), positions and velocities (views of their counted entries)
                c, counts = decoded.columns, decoded.counts
                names = c["name"]
                pos, vel = np.asarray(c["position"], dtype=float), np.asarray(c["velocity"], dtype=float)
                npos, nvel = counts["position"].tolist(), counts["velocity"].tolist()
                for i, stamp in enumerate(stamps):
                    problem = p.on_joint_state(stamp, names[i], pos[i, :npos[i]], vel[i, :nvel[i]],
                                               time_checked=time_checked)
                    if problem and not problem.startswith("estimating"):
                        refused.append(Refused(kind, stamp, problem))
                    if cycle_at is None:
                        results.append(p.cycle(stamp))
                continue
            # IMU, terrain: numeric fields of their sizes, the stages' rows
            imu = kind == MessageKind.IMU
            rows = imu_raw_rows(decoded) if imu else terrain_rows_of(decoded)
            take_rows = p.on_imu_raw if imu else p.on_terrain_rows
            if len(stamps) == 1:
                problem = take_rows(stamps[0], rows)
                if problem:
                    refused.append(Refused(kind, stamps[0], problem))
                continue
            for i, stamp in enumerate(stamps):
                problem = take_rows(stamp, rows[i:i + 1])
                if problem:
                    refused.append(Refused(kind, stamp, problem))
        for now in cycle_at or ():
            results.append(p.cycle(int(now)))
        return EngineOutput(self.outputs(results), results, refused)

    # --- what the node asks between calls -----------------------------------------------------------
    def latest_stamp(self, kind: str) -> Optional[int]:
        """Newest stamp (ns) taken in of 'joint_states', 'imu' or 'terrain' (None before the first)."""
        return self.pipeline.latest_stamp(kind)

    @property
    def latest_joint_stamp(self) -> Optional[int]:
        """Stamp (ns) of the latest joint state taken in (accepted or not)."""
        return self.pipeline.latest_joint_stamp

    def starts_new_timeline(self, stamp_ns: int) -> bool:
        """Whether an input stamped `stamp_ns` (ns) arriving now is a jump back in time."""
        return self.pipeline.starts_new_timeline(stamp_ns)

    def check_time(self, kind: str, stamp_ns: int) -> None:
        """The time-jump check of an input at its arrival (StabilityPipeline.check_time): the
        stamp sync's for a joint state it holds (then run with ``time_checked``)."""
        self.pipeline.check_time(kind, stamp_ns)

    def required_kinds(self) -> tuple[str, ...]:
        """The inputs a cycle needs besides the joint state."""
        return self.pipeline.required_kinds()

    def restart_monitors(self) -> None:
        """Restart the level monitor and the time-to-tip history (after an internal error)."""
        self.pipeline.restart_monitors()

    def outputs(self, results: Sequence[CycleResult]) -> list[Message]:
        """The messages of cycle results in publish order (each with its cycle's stamp)."""
        return [(key, r.stamp_ns, values) for r in results for key, values in
                outputs.cycle_values(r, self.output_settings)]
