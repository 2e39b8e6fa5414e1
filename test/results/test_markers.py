"""/stability/markers: the MarkerArray of an OK, a WARN and an ALARM cycle of thesis Example 1
(namespaces, ids, frame, colours, arrow lengths), and of an UNKNOWN cycle; the rclpy conversion."""
from __future__ import annotations

import math

import numpy as np
import pytest
from model_helpers import params
from results_helpers import example1

from rover_stability.model.margins import ALARM, OK, UNKNOWN, WARN, LevelConfig
from rover_stability.pipeline.reasons import Reason, ReasonCode
from rover_stability.pipeline.stability_pipeline import CycleResult
from rover_stability.results import markers as mk

LEVELS = LevelConfig()
#: The documented colours (docs/guide/monitor.md, Markers), written out here.
GREEN, AMBER, RED, GREY = (0.0, 0.8, 0.2, 1.0), (1.0, 0.65, 0.0, 1.0), (0.9, 0.0, 0.0, 1.0), (0.5, 0.5, 0.5, 1.0)
#: Edge -> physical wheel indices (RF 0, RR 1, LF 2, LR 3): FRONT rf-lf, REAR rr-lr, LEFT lf-lr, RIGHT rf-rr,
#: then the diagonals rf-lr and rr-lf (the model's PAIRS order, written out here).
EDGE_WHEELS = [(0, 2), (1, 3), (2, 3), (0, 1), (0, 3), (1, 2)]


def _cycle(level: int) -> CycleResult:
    t, out, levels = example1("physical")
    i = int(np.flatnonzero(levels == level)[0])
    return CycleResult(stamp_ns=int(round(float(t[i]) * 1e9)), level=level,
                       reasons=() if level == OK else (Reason(ReasonCode.BELOW_WARN, "front", 0.03),),
                       output=out.sample(i), model_input=None, compute_time=0.0)


def _by_key(markers):
    return {(m.ns, m.id): m for m in markers}


def _expected_colour(m_per_w: float):
    return RED if m_per_w <= 0.02 else AMBER if m_per_w <= 0.05 else GREEN


@pytest.mark.parametrize("level", [OK, WARN, ALARM])
def test_markers_of_a_known_cycle(level):
    result = _cycle(level)
    out = result.output
    markers = mk.cycle_markers(result, LEVELS)
    assert markers[0].action == mk.DELETEALL and markers[0].ns == "" and markers[0].id == 0
    assert all(m.action == mk.ADD for m in markers[1:])
    keys = [(m.ns, m.id) for m in markers[1:]]
    edges = [k for k in range(6) if np.isfinite(out.edge_margin_per_weight[0, k])]   # the model's polygon
    assert edges, "a support polygon"
    assert keys == ([("support_polygon", k) for k in edges] + [("contacts", w) for w in range(4)]
                    + [("normal_forces", w) for w in range(4)] + [("centre_of_mass", k) for k in range(3)]
                    + [("universal_force", 0), ("level", 0)])
    by = _by_key(markers)
    contacts = out.contact_points[0]
    colours = []
    for k in edges:
        i, j = EDGE_WHEELS[k]
        e = by[("support_polygon", k)]
        assert e.type == mk.LINE_STRIP
        np.testing.assert_allclose(e.points, [contacts[i], contacts[j]], atol=0)
        assert e.color == _expected_colour(float(out.edge_margin_per_weight[0, k]))
        colours.append(e.color)
    # the minimum edge carries the cycle's level colour (margins from the example's own levels)
    assert _expected_colour(float(np.nanmin(out.edge_margin_per_weight[0]))) == {OK: GREEN, WARN: AMBER,
                                                                               ALARM: RED}[level]
    assert {OK: GREEN, WARN: AMBER, ALARM: RED}[level] in colours
    for w in range(4):
        c = by[("contacts", w)]
        np.testing.assert_allclose(c.position, contacts[w], atol=0)
        loaded = bool(out.in_contact[0, w]) and out.normal_force[0, w] > 0
        assert c.color[3] == (1.0 if loaded else 0.25)
        a = by[("normal_forces", w)]
        assert a.type == mk.ARROW
        start, tip = np.array(a.points)
        np.testing.assert_allclose(start, contacts[w], atol=0)
        # 0.01 m per N along the ground normal
        assert np.linalg.norm(tip - start) == pytest.approx(0.01 * max(out.normal_force[0, w], 0.0), abs=1e-12)
        if out.normal_force[0, w] > 0:
            np.testing.assert_allclose((tip - start) / np.linalg.norm(tip - start), out.surface_normals[0, w],
                                       atol=1e-12)
    com = by[("centre_of_mass", 0)]
    np.testing.assert_allclose(com.position, out.centre_of_mass[0], atol=0)
    top, foot = np.array(by[("centre_of_mass", 1)].points)
    np.testing.assert_allclose(foot[:2], top[:2], atol=0)       # along gravity: -z of the frame
    # Example 1 runs on flat ground: the support plane is the contacts' common height
    assert foot[2] == pytest.approx(float(np.mean(contacts[:, 2])), abs=1e-9)
    uf = by[("universal_force", 0)]
    np.testing.assert_allclose(np.array(uf.points[1]) - np.array(uf.points[0]), 0.01 * out.universal_force[0],
                               atol=1e-12)
    text = by[("level", 0)]
    assert text.type == mk.TEXT_VIEW_FACING and text.text.startswith({OK: "OK", WARN: "WARN", ALARM: "ALARM"}[level])
    assert text.color == {OK: GREEN, WARN: AMBER, ALARM: RED}[level]


def test_markers_of_an_unknown_cycle():
    result = CycleResult(stamp_ns=1_000_000_000, level=UNKNOWN, reasons=(Reason(ReasonCode.NO_IMU),), output=None,
                         model_input=None,
                         compute_time=0.0)
    markers = mk.cycle_markers(result, LEVELS)
    assert [(m.ns, m.id, m.action) for m in markers] == [("", 0, mk.DELETEALL), ("level", 0, mk.ADD)]
    assert markers[1].color == GREY and "UNKNOWN" in markers[1].text and "no imu" in markers[1].text


def test_support_plane_height_on_an_incline():
    pts = np.array([[0.3, 0.2, 0.3 * 0.1 + 0.2 * -0.05 - 0.28], [-0.3, 0.2, -0.03 - 0.01 - 0.28],
                    [0.3, -0.2, 0.03 + 0.01 - 0.28], [-0.3, -0.2, -0.03 + 0.01 - 0.28]])
    assert mk.support_plane_height(pts, 0.05, 0.02) == pytest.approx(0.005 - 0.001 - 0.28, abs=1e-12)
    assert math.isfinite(mk.support_plane_height(pts[:2], 0.0, 0.0))


def test_marker_array_message():
    """The rclpy conversion: one header (frame, stamp) for all, values copied."""
    from builtin_interfaces.msg import Time
    from visualization_msgs.msg import Marker

    from rover_stability.ros.markers import marker_array

    result = _cycle(WARN)
    values = mk.cycle_markers(result, LEVELS)
    arr = marker_array(values, Time(sec=5, nanosec=7), "base_stabilized")
    assert len(arr.markers) == len(values)
    assert arr.markers[0].action == Marker.DELETEALL and mk.ARROW == Marker.ARROW
    assert (mk.LINE_STRIP, mk.SPHERE, mk.TEXT_VIEW_FACING, mk.CYLINDER, mk.LINE_LIST) == (
        Marker.LINE_STRIP, Marker.SPHERE, Marker.TEXT_VIEW_FACING, Marker.CYLINDER, Marker.LINE_LIST)
    for m, v in zip(arr.markers, values):
        assert m.header.frame_id == "base_stabilized" and (m.header.stamp.sec, m.header.stamp.nanosec) == (5, 7)
        assert (m.ns, m.id, m.type) == (v.ns, v.id, v.type)
        assert [(p.x, p.y, p.z) for p in m.points] == [tuple(map(float, p)) for p in v.points]
        assert m.pose.orientation.w == 1.0
        assert (m.color.r, m.color.g, m.color.b, m.color.a) == pytest.approx(v.color)
    assert params().weight > 0


def test_shipped_layouts_show_the_markers():
    """config/stability_monitor.rviz shows /stability/markers in the node's default frame;
    config/foxglove_layout.json has a 3D panel with the markers, plots of the margins and normal
    forces and a level/reason panel, every message path a field of the published messages."""
    import json
    import re

    import yaml
    from conftest import REPO_ROOT

    from rover_stability.pipeline.monitor_settings import SPECS
    from rover_stability_msgs.msg import NormalForces, StabilityMargin

    config = REPO_ROOT / "config"
    frame = next(s.default for s in SPECS if s.name == "frame_id")
    rviz = yaml.safe_load((config / "stability_monitor.rviz").read_text())
    manager = rviz["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == frame
    (markers,) = [d for d in manager["Displays"] if d["Class"] == "rviz_default_plugins/MarkerArray"]
    assert markers["Topic"]["Value"] == "/stability/markers" and markers["Enabled"]
    assert set(markers["Namespaces"]) == set(mk.NAMESPACES)
    fox = json.loads((config / "foxglove_layout.json").read_text())
    panels = fox["configById"]
    kinds = {key.split("!")[0] for key in panels}
    assert {"3D", "Plot", "Indicator", "RawMessages"} <= kinds
    (three_d,) = [v for k, v in panels.items() if k.startswith("3D!")]
    assert three_d["topics"]["/stability/markers"]["visible"]
    fields = {"/stability/margin": StabilityMargin.get_fields_and_field_types(),
              "/stability/normal_forces": NormalForces.get_fields_and_field_types()}
    paths = [p["value"] for k, v in panels.items() if k.startswith("Plot!") for p in v["paths"]]
    paths += [v.get("path") or v.get("topicPath") for k, v in panels.items()
              if k.split("!")[0] in ("Indicator", "RawMessages")]
    assert any("margin_per_weight" in p for p in paths) and any("normal_force[" in p for p in paths)
    assert "/stability/margin.level" in paths and "/stability/margin.reason" in paths
    for p in paths:
        topic, field_path = p.split(".", 1)
        name = re.sub(r"\[\d+\]$", "", field_path)
        assert name in fields[topic], p
    # every panel of the configuration is placed in the layout tree
    placed = set(re.findall(r'"([A-Za-z0-9]+![A-Za-z0-9]+)"', json.dumps(fox["layout"])))
    assert placed == set(panels)
