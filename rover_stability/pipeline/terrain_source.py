"""Where a cycle's ground comes from (the ``terrain_source`` setting), pure Python.

* ``topic``: the TerrainContact topic, as the thesis bags carry it (no fresh good sample: UNKNOWN);
* ``support_plane``: never the topic; the plane through the wheel contacts computed from the
  joints and the IMU attitude (model/support_plane.py), every wheel touching;
* ``grid_map``: an elevation map (grid_map_msgs/GridMap) sampled under the wheels at the
  odometry's pose (pipeline/grid_map_terrain.py); a wheel the map cannot give (NaN cells, outside)
  gets the support plane, with the reason; no fresh map and odometry in one frame: UNKNOWN;
* ``auto`` (default): the topic while a fresh good sample is there, else a fresh map, else the
  support plane.

The support plane needs the platform's attitude from the IMU (attitude_source ``imu``); with the
kinematic attitude (which itself needs terrain) ``auto`` is the topic alone and
``support_plane`` is refused by the configuration.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from rover_stability.model.rover_parameters import RoverParams
from rover_stability.model.support_plane import HINT_CONTACT, support_plane_terrain
from rover_stability.pipeline.config import TerrainSource
from rover_stability.pipeline.grid_map_terrain import ElevationMap, pose_attitude, wheel_terrain
from rover_stability.pipeline.reasons import Reason

#: StabilityMargin.terrain_source of a cycle (never "auto": what was used).
USED_TOPIC = "topic"
USED_SUPPORT_PLANE = "support_plane"
USED_GRID_MAP = "grid_map"


def choose(source: str, topic_usable: bool, plane_possible: bool, map_usable: bool = False) -> str:
    """The terrain a cycle uses: USED_TOPIC, USED_GRID_MAP, USED_SUPPORT_PLANE, or "" when none
    (the chosen input's reason then makes the cycle UNKNOWN). `topic_usable`: a fresh good topic
    sample is there; `map_usable`: a fresh good map and odometry in the same frame;
    `plane_possible`: the IMU attitude is used (attitude_source imu)."""
    if source == TerrainSource.TOPIC:
        return USED_TOPIC if topic_usable else ""
    if source == TerrainSource.SUPPORT_PLANE:
        return USED_SUPPORT_PLANE if plane_possible else ""
    if source == TerrainSource.GRID_MAP:
        return USED_GRID_MAP if map_usable else ""
    if topic_usable:
        return USED_TOPIC
    if map_usable:
        return USED_GRID_MAP
    return USED_SUPPORT_PLANE if plane_possible else ""


def topic_required(source: str, plane_possible: bool, topic_seen: bool) -> bool:
    """Whether a cycle should wait for the terrain topic (the stamp sync's required inputs): always
    for ``topic`` (and ``auto`` without the support plane), never for ``support_plane``, and for
    ``auto`` once a terrain message has been received (a stack without a terrain topic never
    waits for one)."""
    if source == TerrainSource.TOPIC or (source == TerrainSource.AUTO and not plane_possible):
        return True
    if source in (TerrainSource.SUPPORT_PLANE, TerrainSource.GRID_MAP):
        return False
    return topic_seen


@dataclass(frozen=True)
class PlaneTerrain:
    """One sample of support-plane terrain (4,) per wheel, physical order, as a terrain record has it."""

    ground_height: np.ndarray
    slope_longitudinal: np.ndarray
    slope_lateral: np.ndarray
    contact_hint: np.ndarray


def plane_terrain(params: RoverParams, joint_position: np.ndarray, attitude: np.ndarray) -> PlaneTerrain:
    """The support plane under the wheels for one joint state (12,) and REP attitude (3,)
    (raises support_plane.SupportPlaneError, a ValueError, when there is none)."""
    t = support_plane_terrain(params, np.asarray(joint_position, dtype=float)[None, :],
                              np.asarray(attitude, dtype=float)[None, :])
    return PlaneTerrain(ground_height=t.ground_height[0], slope_longitudinal=t.slope_longitudinal[0],
                        slope_lateral=t.slope_lateral[0], contact_hint=t.contact_hint[0])


@dataclass(frozen=True)
class OdometryRecord:
    """The platform's pose from nav_msgs/Odometry: base_link (the platform centre) in frame_id,
    position (3,) m, orientation (4,) x, y, z, w; or the reason it cannot be used."""

    frame_id: str = ""
    position: Optional[np.ndarray] = None
    orientation_xyzw: Optional[np.ndarray] = None
    error: Optional[Reason] = None


def map_terrain(params: RoverParams, emap: ElevationMap, odom: OdometryRecord,
                joint_position: np.ndarray) -> tuple[PlaneTerrain, tuple[str, ...]]:
    """The elevation map under the wheels for one joint state (12,) at the odometry's pose
    (grid_map_terrain.wheel_terrain), every wheel touching (hint CONTACT). A wheel the map cannot
    give gets the support plane at the odometry's attitude (its slopes; its height the plane's,
    moved by the mean offset between the map and the plane at the wheels the map gives), and
    its reason is returned. Raises ValueError (GridMapError, SupportPlaneError,
    QuaternionError) when there is neither."""
    assert odom.position is not None and odom.orientation_xyzw is not None
    t = wheel_terrain(params, emap, odom.position[None, :], odom.orientation_xyzw[None, :],
                      np.asarray(joint_position, dtype=float)[None, :])
    valid = t.valid[0]
    height, long, lat = t.ground_height[0].copy(), t.slope_longitudinal[0].copy(), t.slope_lateral[0].copy()
    notes: tuple[str, ...] = ()
    if not valid.all():
        att, _ = pose_attitude(odom.orientation_xyzw)
        plane = plane_terrain(params, joint_position, att[0])
        offset = float(np.mean(height[valid] - plane.ground_height[valid])) if valid.any() else 0.0
        bad = ~valid
        height[bad] = plane.ground_height[bad] + offset
        long[bad], lat[bad] = plane.slope_longitudinal[bad], plane.slope_lateral[bad]
        notes = tuple(f"{r}: support plane used" for r in t.reasons[0][bad])
    return PlaneTerrain(ground_height=height, slope_longitudinal=long, slope_lateral=lat,
                        contact_hint=np.full(4, HINT_CONTACT, dtype=np.uint8)), notes


#: The terrain columns of a cycle, (k, 4) each, physical wheel order (ModelInput's fields).
TERRAIN_FIELDS = ("ground_height", "slope_longitudinal", "slope_lateral", "contact_hint")


def cycle_terrain(params: RoverParams, use_plane: np.ndarray, topic: dict[str, np.ndarray],
                  joint_position: np.ndarray, attitude: np.ndarray | None
                  ) -> tuple[dict[str, np.ndarray], dict[int, str]]:
    """The terrain stage: the ground under the wheels of k cycles from each one's source, the
    topic's rows (`topic`: TERRAIN_FIELDS -> (k, 4), its rows where `use_plane` is False) or the
    support plane from the joints (k, 12) and the IMU attitude (k, 3) where `use_plane` (k,) is
    True. Returns the columns and, per cycle without a support plane, why (the support plane's
    error). A new source slots in here."""
    out = {name: np.array(topic[name]) for name in TERRAIN_FIELDS}
    rows = np.flatnonzero(np.asarray(use_plane, bool))
    errors: dict[int, str] = {}
    if rows.size == 0:
        return out, errors
    assert attitude is not None
    pos, att = np.asarray(joint_position, float)[rows], np.asarray(attitude, float)[rows]
    # one cycle per call: the plane's least squares (einsum) round differently in a stack, and a
    # cycle must give the same bits whatever block it comes in (the node's one, evaluate's many)
    planes, kept = [], []
    with np.errstate(all="ignore"):
        for j, r in enumerate(rows.tolist()):
            try:
                planes.append(support_plane_terrain(params, pos[j:j + 1], att[j:j + 1]))
                kept.append(r)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                errors[r] = str(exc) or type(exc).__name__
    good = np.array(kept, dtype=np.intp)
    for name in TERRAIN_FIELDS:
        if planes:
            column = np.concatenate([getattr(p, name) for p in planes])
            out[name] = out[name].astype(column.dtype, copy=False)
            out[name][good] = column
    return out, errors
