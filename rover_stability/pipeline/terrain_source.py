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
