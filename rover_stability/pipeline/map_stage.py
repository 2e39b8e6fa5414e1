"""The elevation-map stage of a whole recording (pipeline/batch; pure numpy, no ROS).

The grid map and odometry messages of a recording come a few per second, each a whole map: they
are taken in as the node takes them, by the input stage's own methods
(:meth:`InputStage.on_grid_map` / :meth:`InputStage.on_odometry`, in arrival order, log time:
each before the first joint state that arrives after it or at its log time, the order of
bag_io.InputArrays.pipeline_messages), and each cycle asks for its map and odometry at its
joint-state stamp with :meth:`InputStage.map_inputs`, so the batch chooses and refuses exactly
as the per-cycle pipeline does. The ground of a cycle that
uses the map is :func:`terrain_source.map_terrain` (the per-cycle pipeline's function).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from rover_stability.model.rover_parameters import RoverParams
from rover_stability.pipeline.config import PipelineConfig
from rover_stability.pipeline.grid_map_terrain import ElevationMap
from rover_stability.pipeline.input_stage import InputStage, MessageKind
from rover_stability.pipeline.reasons import Reason, ReasonCode
from rover_stability.pipeline.terrain_source import OdometryRecord, PlaneTerrain, map_terrain

#: A map input message: (kind: grid_map or odometry, header stamp ns, payload), bag_io.read_map_messages.
MapMessage = tuple[str, int, Mapping[str, Any]]
#: What map_terrain may raise for a map it cannot read under the wheels.
_MAP_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError)


@dataclass(frozen=True)
class MapInputs:
    """The map messages of a recording (bag_io.read_map_messages) in arrival order: messages (m,)
    MapMessage, log_ns (m,) int64 their log times (non-decreasing)."""

    messages: Sequence[MapMessage] = ()
    log_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.messages)

    def take(self, rows: np.ndarray) -> MapInputs:
        """The messages `rows` (int indices, ascending), in that order."""
        return MapInputs([self.messages[i] for i in np.asarray(rows, dtype=np.intp).tolist()],
                         np.asarray(self.log_ns, dtype=np.int64)[rows])


@dataclass(frozen=True)
class MapSelection:
    """Per cycle (n,) of a recording: the map and odometry selected (None when not consulted or
    not usable), the map's reason (None without one), and refuse: the reason is the frames'
    mismatch (InputStage.map_inputs)."""

    maps: list[Optional[ElevationMap]]
    odometry: list[Optional[OdometryRecord]]
    reasons: list[Optional[Reason]]
    refuse: np.ndarray


def select_maps(params: RoverParams, config: PipelineConfig, maps: MapInputs, joint_ns: np.ndarray,
                joint_log_ns: np.ndarray, topic_reasons: Mapping[int, Reason]) -> MapSelection:
    """The map inputs of the cycles of one timeline at the joint-state stamps `joint_ns` (n,)
    int64, in arrival order (their log times `joint_log_ns` (n,), non-decreasing); `maps`: the
    timeline's map messages in arrival order, each taken in before the cycles whose joint state
    arrived at or after its log time (a map before a joint state at equal log times, as
    KIND_ORDER says); `topic_reasons`: cycle index -> why the terrain topic is not usable there
    (the map is consulted under auto only then)."""
    stage = InputStage(params, config)
    ordered = list(maps.messages)
    # the map messages received before each cycle (n,): those logged at or before its joint state
    received = np.searchsorted(np.asarray(maps.log_ns, dtype=np.int64), np.asarray(joint_log_ns, dtype=np.int64),
                               side="right").tolist()
    n = int(joint_ns.shape[0])
    chosen: list[Optional[ElevationMap]] = [None] * n
    odometry: list[Optional[OdometryRecord]] = [None] * n
    reasons: list[Optional[Reason]] = [None] * n
    refuse = np.zeros(n, dtype=bool)
    k = 0
    for i, t in enumerate(np.asarray(joint_ns, dtype=np.int64).tolist()):
        while k < received[i]:
            kind, stamp, payload = ordered[k]
            if kind == MessageKind.GRID_MAP:
                stage.on_grid_map(int(stamp), **payload)
            elif kind == MessageKind.ODOMETRY:
                stage.on_odometry(int(stamp), **payload)
            else:
                raise ValueError(f"select_maps: {kind!r} is not a map input ({MessageKind.GRID_MAP}, "
                                 f"{MessageKind.ODOMETRY})")
            k += 1
        chosen[i], odometry[i], reasons[i], refuse[i] = stage.map_inputs(t, topic_reasons.get(i))
    return MapSelection(chosen, odometry, reasons, refuse)


def map_ground(params: RoverParams, emap: ElevationMap, odom: OdometryRecord, joint_position: np.ndarray
               ) -> tuple[Optional[PlaneTerrain], tuple[str, ...], Optional[Reason]]:
    """The ground of one cycle that uses the map (terrain_source.map_terrain: joint_position (12,)):
    (terrain, notes, None), or (None, (), the GRID_MAP_BAD reason) when the map cannot give it."""
    try:
        with np.errstate(all="ignore"):
            terrain, notes = map_terrain(params, emap, odom, joint_position)
    except _MAP_ERRORS as exc:
        return None, (), Reason(ReasonCode.GRID_MAP_BAD, detail=str(exc) or type(exc).__name__)
    return terrain, notes, None
