"""Where a cycle's ground comes from (the ``terrain_source`` setting), pure Python.

* ``topic``: the TerrainContact topic, as the thesis bags carry it (no fresh good sample: UNKNOWN);
* ``support_plane``: never the topic; the plane through the wheel contacts computed from the
  joints and the IMU attitude (model/support_plane.py), every wheel touching;
* ``auto`` (default): the topic while a fresh good sample is there, the support plane otherwise.

The support plane needs the platform's attitude from the IMU (attitude_source ``imu``); with the
kinematic attitude (which itself needs terrain) ``auto`` is the topic alone and
``support_plane`` is refused by the configuration.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rover_stability.model.rover_parameters import RoverParams
from rover_stability.model.support_plane import support_plane_terrain
from rover_stability.pipeline.config import TerrainSource

#: StabilityMargin.terrain_source of a cycle (never "auto": what was used).
USED_TOPIC = "topic"
USED_SUPPORT_PLANE = "support_plane"


def choose(source: str, topic_usable: bool, plane_possible: bool) -> str:
    """The terrain a cycle uses: USED_TOPIC, USED_SUPPORT_PLANE, or "" when neither (the topic's
    reason then makes the cycle UNKNOWN). `topic_usable`: a fresh good topic sample is there;
    `plane_possible`: the IMU attitude is used (attitude_source imu)."""
    if source == TerrainSource.TOPIC:
        return USED_TOPIC if topic_usable else ""
    if source == TerrainSource.SUPPORT_PLANE:
        return USED_SUPPORT_PLANE if plane_possible else ""
    if topic_usable:
        return USED_TOPIC
    return USED_SUPPORT_PLANE if plane_possible else ""


def topic_required(source: str, plane_possible: bool, topic_seen: bool) -> bool:
    """Whether a cycle should wait for the terrain topic (the stamp sync's required inputs): always
    for ``topic`` (and ``auto`` without the support plane), never for ``support_plane``, and for
    ``auto`` once a terrain message has been received (a stack without a terrain topic never
    waits for one)."""
    if source == TerrainSource.TOPIC or (source == TerrainSource.AUTO and not plane_possible):
        return True
    if source == TerrainSource.SUPPORT_PLANE:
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
