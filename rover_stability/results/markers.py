"""/stability/markers as plain values (no ROS import): what RViz2 and Foxglove draw of one cycle.

:func:`cycle_markers` turns a CycleResult into a list of :class:`MarkerValues`, one per
visualization_msgs/Marker of the MarkerArray, in publish order; ros/markers.py copies them into
rclpy messages. All geometry is in the outputs' frame (``frame_id``, default base_stabilized:
gravity-aligned, at the platform centre, REP 103, turned with the heading), the frame
ModelOutput's contact points, normals, centre of mass and forces are given in.

The array, in order (namespace, id, type):

* ns "", id 0: DELETEALL, first, so markers of a previous cycle never linger;
* ``support_polygon``, id = the edge's index in model/support.PAIRS (0-3 front, rear, left, right; 4 rf-lr,
  5 rr-lf, diagonals of a triangle): LINE_STRIP through its two contacts, coloured by
  the level of its own margin (LEVEL_COLOURS);
* ``contacts``, id = wheel index (RF 0, RR 1, LF 2, LR 3): SPHERE at the contact point,
  CONTACT_COLOUR, alpha UNLOADED_ALPHA when the wheel carries no load;
* ``normal_forces``, id = wheel index: ARROW from the contact along the ground normal, FORCE_SCALE m/N;
* ``centre_of_mass``, ids 0/1/2: SPHERE at it, LINE_LIST along gravity (-z) to the support plane,
  CYLINDER (a flat disc) at its projection;
* ``universal_force``, id 0: ARROW from the platform centre, FORCE_SCALE m/N;
* ``level``, id 0: TEXT_VIEW_FACING with level, minimum margin per weight and reason.

An UNKNOWN cycle draws only DELETEALL and the ``level`` text (grey, with the reason): nothing
drawn is ever from bad inputs.

The edges come from :func:`support_edges`, the one place that says which edges the polygon has:
the model's support polygon (issue 11: ModelOutput.edge_margin_per_weight, NaN for a pair that
is not an edge), each coloured by its own exact edge margin.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from rover_stability.model.frames import EDGES, WHEELS
from rover_stability.model.margins import (
    ALARM,
    LEVEL_NAMES,
    OK,
    UNKNOWN,
    WARN,
    LevelConfig,
)

if TYPE_CHECKING:
    from rover_stability.pipeline.cycle_result import CycleResult

# visualization_msgs/Marker constants (the message's own values).
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST = 0, 1, 2, 3, 4, 5
TEXT_VIEW_FACING = 9
ADD, DELETE, DELETEALL = 0, 2, 3

#: Length of a force arrow per newton (m/N): Conf_0's 10.89 N per wheel at rest is 0.109 m.
FORCE_SCALE = 0.01
#: RGBA per level: OK green, WARN amber, ALARM red, UNKNOWN grey.
LEVEL_COLOURS: dict[int, tuple[float, float, float, float]] = {
    OK: (0.0, 0.8, 0.2, 1.0), WARN: (1.0, 0.65, 0.0, 1.0), ALARM: (0.9, 0.0, 0.0, 1.0),
    UNKNOWN: (0.5, 0.5, 0.5, 1.0)}
CONTACT_COLOUR = (0.1, 0.3, 0.9, 1.0)
#: Alpha of an unloaded wheel's contact point and force arrow.
UNLOADED_ALPHA = 0.25
FORCE_COLOUR = (0.1, 0.3, 0.9, 1.0)
UNIVERSAL_FORCE_COLOUR = (0.8, 0.0, 0.8, 1.0)
COM_COLOUR = (1.0, 1.0, 0.0, 1.0)
EDGE_WIDTH = 0.01          # m (line width)
CONTACT_DIAMETER = 0.03    # m
COM_DIAMETER = 0.04        # m
ARROW_SHAFT = 0.008        # m (shaft diameter; head 2x, head length 0.02 m)
TEXT_HEIGHT = 0.05         # m
TEXT_Z = 0.25              # m above the platform centre
#: Namespaces, in publish order after DELETEALL.
NAMESPACES = ("support_polygon", "contacts", "normal_forces", "centre_of_mass", "universal_force", "level")
#: A wheel with a normal force at or below this is drawn unloaded (N).
LOADED_FORCE = 1e-9

Vec = tuple[float, float, float]
RGBA = tuple[float, float, float, float]


@dataclass(frozen=True)
class MarkerValues:
    """One visualization_msgs/Marker: ns, id, type, action, pose position (orientation is the
    identity), scale, colour, points (and per-point colours, empty = `color`) and text."""

    ns: str
    id: int
    type: int
    action: int = ADD
    position: Vec = (0.0, 0.0, 0.0)
    scale: Vec = (1.0, 1.0, 1.0)
    color: RGBA = (1.0, 1.0, 1.0, 1.0)
    points: tuple[Vec, ...] = field(default_factory=tuple)
    text: str = ""


@dataclass(frozen=True)
class SupportEdge:
    """An edge of the support polygon: name, the two wheels (indices in WHEELS), margin per weight (m)."""

    name: str
    wheels: tuple[int, int]
    margin_per_weight: float


#: The thesis's four edges as wheel pairs (physical order RF 0, RR 1, LF 2, LR 3).
THESIS_EDGE_WHEELS: dict[str, tuple[int, int]] = {"front": (0, 2), "rear": (1, 3), "left": (2, 3), "right": (0, 1)}


def support_edges(result: CycleResult) -> list[SupportEdge]:
    """The support polygon's edges of a known cycle, from the model output (model/support.py:
    ModelOutput.edge_margin_per_weight in PAIRS order, NaN for a pair that is not an edge); the
    id of an edge marker is its index in PAIRS (0-3 the rectangle's front, rear, left, right,
    4 rf-lr and 5 rr-lf the diagonals of a triangle)."""
    out = result.output
    assert out is not None
    per_weight = getattr(out, "edge_margin_per_weight", None)
    if per_weight is None:                     # a model without the polygon: the thesis's four edges
        return [SupportEdge(name, THESIS_EDGE_WHEELS[name], float(out.margin_per_weight[0, k]))
                for k, name in enumerate(EDGES)]
    from rover_stability.model.support import PAIR_NAMES, PAIRS
    return [SupportEdge(PAIR_NAMES[k], (int(PAIRS[k][0]), int(PAIRS[k][1])), float(per_weight[0, k]))
            for k in range(len(PAIRS)) if math.isfinite(float(per_weight[0, k]))]


def _edge_id(edge: SupportEdge) -> int:
    """The marker id of an edge: its index in model/support.PAIRS (0-3 = frames.EDGES order)."""
    from rover_stability.model.support import PAIRS
    for k, (a, b) in enumerate(PAIRS):
        if {int(a), int(b)} == set(edge.wheels):
            return k
    raise ValueError(f"no wheel pair {edge.wheels}")


def edge_level(margin_per_weight: float, levels: LevelConfig) -> int:
    """The level an edge's own margin per weight has by the thresholds (no hysteresis)."""
    if not math.isfinite(margin_per_weight):
        return UNKNOWN
    if margin_per_weight <= levels.alarm:
        return ALARM
    if margin_per_weight <= levels.warn:
        return WARN
    return OK


def _v(a: np.ndarray) -> Vec:
    return (float(a[0]), float(a[1]), float(a[2]))


def _faded(c: RGBA, loaded: bool) -> RGBA:
    return c if loaded else (c[0], c[1], c[2], UNLOADED_ALPHA)


def support_plane_height(points: np.ndarray, x: float, y: float) -> float:
    """Height at (x, y) of the least-squares plane z = c0 + c1 x + c2 y through the contact points
    (4, 3) (exact when they are coplanar); the mean height when they do not span a plane."""
    A = np.column_stack([np.ones(len(points)), points[:, 0], points[:, 1]])
    if np.linalg.matrix_rank(A) < 3:
        return float(points[:, 2].mean())
    c, *_ = np.linalg.lstsq(A, points[:, 2], rcond=None)
    return float(c[0] + c[1] * x + c[2] * y)


def _text(result: CycleResult, margin_min: float | None) -> str:
    head = LEVEL_NAMES[result.level]
    if margin_min is not None and math.isfinite(margin_min):
        head += f"  {margin_min:.3f} m"
    return f"{head}\n{result.reason}" if result.reason else head


def cycle_markers(result: CycleResult, levels: LevelConfig) -> list[MarkerValues]:
    """The MarkerArray of one cycle (see the module docstring), DELETEALL first."""
    markers = [MarkerValues(ns="", id=0, type=ARROW, action=DELETEALL)]
    out = result.output
    if out is None or result.level == UNKNOWN:
        markers.append(MarkerValues(ns="level", id=0, type=TEXT_VIEW_FACING, position=(0.0, 0.0, TEXT_Z),
                                    scale=(0.0, 0.0, TEXT_HEIGHT), color=LEVEL_COLOURS[UNKNOWN],
                                    text=_text(result, None)))
        return markers
    contacts = np.asarray(out.contact_points[0], dtype=float)           # (4, 3) m
    normals = np.asarray(out.surface_normals[0], dtype=float)           # (4, 3) unit
    forces = np.asarray(out.normal_force[0], dtype=float)               # (4,) N
    for edge in support_edges(result):
        i, j = edge.wheels
        k = _edge_id(edge)
        markers.append(MarkerValues(ns="support_polygon", id=k, type=LINE_STRIP, scale=(EDGE_WIDTH, 0.0, 0.0),
                                    color=LEVEL_COLOURS[edge_level(edge.margin_per_weight, levels)],
                                    points=(_v(contacts[i]), _v(contacts[j]))))
    loaded = [bool(out.in_contact[0, w]) and forces[w] > LOADED_FORCE for w in range(len(WHEELS))]
    for w in range(len(WHEELS)):
        markers.append(MarkerValues(ns="contacts", id=w, type=SPHERE, position=_v(contacts[w]),
                                    scale=(CONTACT_DIAMETER,) * 3, color=_faded(CONTACT_COLOUR, loaded[w])))
    for w in range(len(WHEELS)):
        tip = contacts[w] + FORCE_SCALE * max(forces[w], 0.0) * normals[w]
        markers.append(MarkerValues(ns="normal_forces", id=w, type=ARROW,
                                    scale=(ARROW_SHAFT, 2 * ARROW_SHAFT, 0.02),
                                    color=_faded(FORCE_COLOUR, loaded[w]), points=(_v(contacts[w]), _v(tip))))
    com = np.asarray(out.centre_of_mass[0], dtype=float)
    ground = np.array([com[0], com[1], support_plane_height(contacts, com[0], com[1])])
    markers.append(MarkerValues(ns="centre_of_mass", id=0, type=SPHERE, position=_v(com),
                                scale=(COM_DIAMETER,) * 3, color=COM_COLOUR))
    markers.append(MarkerValues(ns="centre_of_mass", id=1, type=LINE_LIST, scale=(EDGE_WIDTH / 2, 0.0, 0.0),
                                color=COM_COLOUR, points=(_v(com), _v(ground))))
    markers.append(MarkerValues(ns="centre_of_mass", id=2, type=CYLINDER, position=_v(ground),
                                scale=(COM_DIAMETER, COM_DIAMETER, 0.002), color=COM_COLOUR))
    f = np.asarray(out.universal_force[0], dtype=float)
    markers.append(MarkerValues(ns="universal_force", id=0, type=ARROW, scale=(ARROW_SHAFT, 2 * ARROW_SHAFT, 0.02),
                                color=UNIVERSAL_FORCE_COLOUR, points=((0.0, 0.0, 0.0), _v(FORCE_SCALE * f))))
    markers.append(MarkerValues(ns="level", id=0, type=TEXT_VIEW_FACING, position=(0.0, 0.0, TEXT_Z),
                                scale=(0.0, 0.0, TEXT_HEIGHT), color=LEVEL_COLOURS[result.level],
                                text=_text(result, float(out.margin_min_per_weight[0]))))
    return markers
