"""Terrain from an elevation map (pipeline/grid_map_terrain.py, terrain_source grid_map).

The maps are written by test/grid_map_helpers.py from grid_map's conventions (cell positions,
circular buffer, column-major Float32MultiArray), not by the code under test. Expected values:
hand formulas of a plane's height and angles, an analytic curved surface with the interpolation
error bound of its cell size, and the /terrain bag's own results (the thesis bags evaluated with
their TerrainContact messages).

Tolerances, derived:
* the map stores float32 (grid_map's layers): a height h is stored to half a float32 spacing at
  |h|, bilinear interpolation (a convex combination) keeps that bound: H_TOL(h) = spacing(h);
* slopes from the normal layers: each float32 component to 2^-24 relative, the angle (asin / atan2
  of two or three components, renormalised) to about 4 x 2^-24; with a factor 4 of margin
  SLOPE_TOL_NORMALS = 16 x 2^-24 = 9.5e-7 rad;
* slopes from the plane fit over the footprint (radius r >= 1.5 cells): height errors e over a
  baseline r tilt the plane by at most ~e / r; 4 e / r;
* on a curved surface, bilinear interpolation errs by at most res^2 / 8 (max|h_xx| + max|h_yy|)
  (the tensor-product linear interpolation bound), the interpolated normal alike by
  res^2 / 8 times its second derivatives (~ 2 A k^3 for h = A sin(k x) sin(k y)), the plane fit's
  gradient by about r max|h''| (the quadratic remainder over the footprint);
* margins: a slope error d moves a rim contact by a4 d (and the normal forces with it); margins
  within 10 a4 (slope tolerance) + float32's share of the heights (which the IMU-attitude model
  uses only to find lifted wheels).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO_ROOT
from grid_map_helpers import (
    bag_messages,
    cell_centers,
    field_layers,
    grid_map_payload,
    hints_contact,
    map_messages,
    moved_map,
    snapped_center,
    start_index,
    windowed,
    write_map_bag,
)
from model_helpers import params

from rover_stability.model import frames as fr
from rover_stability.model.attitude import (
    attitude_to_quaternion_rep,
    heading,
    quaternion_to_rotation_rep,
    rotate_about_vertical,
)
from rover_stability.model.margins import UNKNOWN
from rover_stability.model.support_plane import contact_points
from rover_stability.pipeline import grid_map_terrain as gmt
from rover_stability.pipeline.config import PipelineConfig
from rover_stability.pipeline.grid_map_terrain import pose_attitude
from rover_stability.pipeline.stability_pipeline import StabilityPipeline, sort_messages
from rover_stability.pipeline.terrain_source import USED_GRID_MAP, USED_SUPPORT_PLANE, USED_TOPIC

THESIS_BAGS = REPO_ROOT / "bags" / "thesis"
SLOPE_TOL_NORMALS = 4 * 2.0 ** -24 * 4          # rad
FLOAT32_REL = 2.0 ** -24


def h_tol(h_max: float) -> float:
    return float(np.spacing(np.float32(h_max)))


def random_joints(rng: np.random.Generator, n: int) -> np.ndarray:
    """Joints (n, 12) uniform within config/rover.yaml's joint limits (wheels in [-pi, pi])."""
    limits = params().joint_limits
    finite = np.isfinite(limits).all(axis=1)
    q = np.zeros((n, 12))
    q[:, finite] = rng.uniform(limits[finite, 0], limits[finite, 1], (n, int(finite.sum())))
    q[:, ~finite] = rng.uniform(-math.pi, math.pi, (n, int((~finite).sum())))
    return q


def random_pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    pos = np.array([rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(2.0, 4.0)])
    rpy = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(-math.pi, math.pi)])
    return pos, attitude_to_quaternion_rep(fr.attitude_from_rep(rpy[None]))[0]


def heading_gradient(g_world: np.ndarray, q_xyzw: np.ndarray) -> np.ndarray:
    """A world gradient (2,) seen from the heading frame of an orientation (by hand: the frame
    turned by the heading of attitude.heading)."""
    psi = float(heading(quaternion_to_rotation_rep(q_xyzw)))
    c, s = math.cos(psi), math.sin(psi)
    return np.array([c * g_world[0] - s * g_world[1], s * g_world[0] + c * g_world[1]])


# --- a plane, any pose ---------------------------------------------------------------------------
@pytest.mark.parametrize("normals", [True, False], ids=["normal_layers", "plane_fit"])
@pytest.mark.parametrize("res", [0.02, 0.05])
def test_plane_under_random_poses(normals: bool, res: float) -> None:
    """z = c + gx x + gy y: every wheel's height is the plane's at its contact, its angles the
    plane's seen from the rover's heading (hand formula), at random poses and joints, the map
    moved through the circular buffer."""
    rng = np.random.default_rng(2201)
    g = np.array([0.21, -0.13])

    def plane(x, y):
        return 3.0 + g[0] * x + g[1] * y, np.full_like(x, g[0]), np.full_like(x, g[1])

    n_h = math.sqrt(1.0 + g @ g)
    for _ in range(12):
        pos, q = random_pose(rng)
        joints = random_joints(rng, 1)
        emap = gmt.elevation_map(stamp_ns=0, layer="elevation",
                                 **moved_map(lambda c: field_layers(plane, c, normals=normals), pos, res=res))
        assert (emap.normal is not None) == normals
        t = gmt.wheel_terrain(params(), emap, pos[None], q[None], joints)
        assert t.valid.all(), t.reasons
        cp = t.contact_points[0]
        z = 3.0 + g[0] * cp[:, 0] + g[1] * cp[:, 1]
        np.testing.assert_allclose(t.ground_height[0], z, rtol=0, atol=h_tol(float(np.abs(z).max())))
        gh = heading_gradient(g, q)
        long, lat = math.asin(-gh[0] / n_h), math.atan(gh[1])
        r = max(params().wheel_radius, gmt.FOOTPRINT_CELLS * res)
        tol = SLOPE_TOL_NORMALS if normals else 4 * h_tol(float(np.abs(z).max())) / r
        np.testing.assert_allclose(t.slope_longitudinal[0], long, rtol=0, atol=tol)
        np.testing.assert_allclose(t.slope_lateral[0], lat, rtol=0, atol=tol)
        # the contacts are the model's at that slope, placed by the odometry's pose
        att, psi = pose_attitude(q)
        rel = contact_points(params(), joints, att, t.slope_longitudinal)[0]
        np.testing.assert_allclose(cp, pos + rotate_about_vertical(rel, -psi[0]), rtol=0, atol=1e-12)


def test_layouts_and_buffer_positions_agree() -> None:
    """Row-major and column-major data, a start index of zero and a moved buffer: the same map
    (the values of each cell at its position)."""
    res, length = 0.05, (1.5, 1.0)

    def layers(c):
        return {"elevation": 10.0 * c[..., 0] + c[..., 1]}      # each cell's value names its position

    pos = np.array([3.3, -1.7, 0.0])
    a = gmt.elevation_map(stamp_ns=0, layer="elevation", **moved_map(layers, pos, res=res, length=length))
    b = gmt.elevation_map(stamp_ns=0, layer="elevation",
                          **moved_map(layers, pos, res=res, length=length, row_major=True))
    center = snapped_center(pos, res)
    c = gmt.elevation_map(stamp_ns=0, layer="elevation", **grid_map_payload(
        layers(cell_centers(center, length, res)), center=center, length=length, resolution=res))
    assert a.shape == (30, 20)
    assert start_index(center, res, a.shape) != (0, 0)
    np.testing.assert_array_equal(a.elevation, b.elevation)
    np.testing.assert_array_equal(a.elevation, c.elevation)
    np.testing.assert_allclose(a.elevation, layers(cell_centers(center, length, res))["elevation"], atol=1e-5)
    # bilinear at a cell centre is that cell; half-way between two is their mean
    centers = a.cell_centers()
    idx = a.fractional_index(centers[7, 5])
    np.testing.assert_allclose(idx, [7, 5], atol=1e-9)
    mid = gmt.bilinear(a.elevation, a.fractional_index((centers[7, 5] + centers[8, 6]) / 2))
    assert mid == pytest.approx(np.mean(a.elevation[7:9, 5:7]), abs=1e-6)
    assert np.isnan(gmt.bilinear(a.elevation, a.fractional_index(centers[0, 0] + [0.01, 0.0])))   # off the map


def test_bad_maps_are_refused_with_a_reason() -> None:
    pos = np.array([0.0, 0.0, 0.0])
    good = moved_map(lambda c: {"elevation": np.zeros(c.shape[:2])}, pos, res=0.05, length=(1.0, 1.0))
    with pytest.raises(gmt.GridMapError, match="no layer 'height'"):
        gmt.elevation_map(stamp_ns=0, layer="height", **good)
    bad = dict(good, length_x=2.0)
    with pytest.raises(gmt.GridMapError, match="is 20 x 20 cells"):
        gmt.elevation_map(stamp_ns=0, layer="elevation", **bad)
    bad = dict(good, data=[dict(good["data"][0], labels=["x", "y"])])
    with pytest.raises(gmt.GridMapError, match="layout labels"):
        gmt.elevation_map(stamp_ns=0, layer="elevation", **bad)
    for q in ([math.sin(0.1), 0.0, 0.0, math.cos(0.1)], [0.0, 0.0, math.sin(0.1), math.cos(0.1)]):
        with pytest.raises(gmt.GridMapError, match="is not the identity"):     # tilted, turned
            gmt.elevation_map(stamp_ns=0, layer="elevation", **dict(good, orientation_xyzw=q))


# --- a curved surface: the cell size's error bound -------------------------------------------------
@pytest.mark.parametrize("res", [0.02, 0.05])
def test_curved_surface_within_the_cell_size_bound(res: float) -> None:
    A, k = 0.15, 2.0 * math.pi / 1.5                 # 15 cm bumps, 1.5 m wavelength

    def surface(x, y):
        return (3.0 + A * np.sin(k * x) * np.sin(k * y), A * k * np.cos(k * x) * np.sin(k * y),
                A * k * np.sin(k * x) * np.cos(k * y))

    rng = np.random.default_rng(77)
    h_bound = res ** 2 / 8 * (2 * A * k ** 2) + h_tol(3.2)
    n_bound = res ** 2 / 8 * (4 * A * k ** 3) + SLOPE_TOL_NORMALS
    r = max(params().wheel_radius, gmt.FOOTPRINT_CELLS * res)
    fit_bound = 2 * A * k ** 2 * r
    worst = {"h": 0.0, "n": 0.0, "fit": 0.0}
    for _ in range(8):
        pos, q = random_pose(rng)
        joints = random_joints(rng, 1)
        for normals in (True, False):
            emap = gmt.elevation_map(stamp_ns=0, layer="elevation", **moved_map(
                lambda c, normals=normals: field_layers(surface, c, normals=normals), pos, res=res))
            t = gmt.wheel_terrain(params(), emap, pos[None], q[None], joints)
            assert t.valid.all()
            cp = t.contact_points[0]
            z, gx, gy = surface(cp[:, 0], cp[:, 1])
            worst["h"] = max(worst["h"], float(np.abs(t.ground_height[0] - z).max()))
            gh = np.array([heading_gradient(np.array([a, b]), q) for a, b in zip(gx, gy)])
            long = np.arcsin(-gh[:, 0] / np.sqrt(1 + gx ** 2 + gy ** 2))
            lat = np.arctan(gh[:, 1])
            err = max(float(np.abs(t.slope_longitudinal[0] - long).max()),
                      float(np.abs(t.slope_lateral[0] - lat).max()))
            worst["n" if normals else "fit"] = max(worst["n" if normals else "fit"], err)
    assert worst["h"] <= h_bound, (worst, h_bound)
    assert worst["n"] <= n_bound, (worst, n_bound)
    assert worst["fit"] <= fit_bound, (worst, fit_bound)


# --- the pipeline: the thesis surfaces against the /terrain bag -------------------------------------
#: One test of each thesis surface (scenarios/surfaces.py): flat, step, incline, flat then incline,
#: sinusoid, non-uniform.
SURFACE_CASES = [(1, 1), (5, 1), (7, 1), (8, 1), (9, 1), (10, 1)]
def _run(messages, **config):
    return StabilityPipeline(params(), PipelineConfig(**config)).run_messages(messages)


def _compare(expected, actual, *, slope_tol: float, h_max: float) -> dict[str, float]:
    assert len(expected) == len(actual)
    worst = {"margin": 0.0, "height": 0.0, "slope": 0.0}
    margin_tol = 10 * params().wheel_radius * slope_tol + 1e-9
    for e, a in zip(expected, actual):
        assert a.level == e.level and a.reason == e.reason, (a.stamp_ns, a.reason, e.reason)
        assert a.lifted_wheels == e.lifted_wheels
        if e.output is None:
            continue
        assert a.terrain_source == USED_GRID_MAP and e.terrain_source == USED_TOPIC
        assert a.terrain_notes == ()
        ei, ai = e.model_input, a.model_input
        worst["height"] = max(worst["height"], float(np.abs(ai.ground_height - ei.ground_height).max()))
        worst["slope"] = max(worst["slope"], float(np.abs(ai.slope_longitudinal - ei.slope_longitudinal).max()),
                             float(np.abs(ai.slope_lateral - ei.slope_lateral).max()))
        d = np.abs(a.output.margin_per_weight - e.output.margin_per_weight)
        worst["margin"] = max(worst["margin"], float(np.nanmax(d)) if np.isfinite(d).any() else 0.0)
        np.testing.assert_array_equal(np.isnan(a.output.margin_per_weight), np.isnan(e.output.margin_per_weight))
    assert worst["height"] <= h_tol(h_max), worst
    assert worst["slope"] <= slope_tol, worst
    assert worst["margin"] <= margin_tol, (worst, margin_tol)
    return worst


@pytest.mark.parametrize(("case", "test"), SURFACE_CASES, ids=[f"case{c:02d}" for c, _ in SURFACE_CASES])
def test_thesis_surface_map_gives_the_terrain_bags_results(case: int, test: int) -> None:
    messages = windowed(bag_messages(case, test))
    lifted_by_hint = any(np.any(p["contact_hint"] == 2) for k, _, p in messages if k == "terrain")
    assert lifted_by_hint == (case in (5, 6))
    expected = _run(hints_contact(messages), terrain_source="topic")
    assert sum(r.level != UNKNOWN for r in expected) > 0.9 * len(expected)
    h_max = max(float(np.abs(p["ground_height"]).max()) for k, _, p in messages if k == "terrain") + 1.0
    actual = _run(map_messages(messages, case, test, res=0.04), terrain_source="grid_map")
    _compare(expected, actual, slope_tol=SLOPE_TOL_NORMALS, h_max=h_max)


def test_thesis_sinusoid_by_plane_fit() -> None:
    """The sinusoid (case 9) without normal layers: slopes by the footprint's plane fit, within its
    float32 tolerance (4 spacing(h) / r), margins within 10 a4 times that."""
    messages = windowed(bag_messages(9, 1), ((99.75, 100.25),))
    expected = _run(hints_contact(messages), terrain_source="topic")
    h_max = max(float(np.abs(p["ground_height"]).max()) for k, _, p in messages if k == "terrain") + 1.0
    res = 0.04
    r = max(params().wheel_radius, gmt.FOOTPRINT_CELLS * res)
    actual = _run(map_messages(messages, 9, 1, res=res, normals=False), terrain_source="grid_map")
    _compare(expected, actual, slope_tol=4 * h_tol(h_max) / r, h_max=h_max)


@pytest.mark.exhaustive
@pytest.mark.parametrize("res", [0.02, 0.05])
@pytest.mark.parametrize(("case", "test"), [(c, t) for c in range(1, 11) for t in (1, 2, 3)])
def test_every_thesis_bag_every_cycle(case: int, test: int, res: float) -> None:
    messages = bag_messages(case, test)
    expected = _run(hints_contact(messages), terrain_source="topic")
    h_max = max(float(np.abs(p["ground_height"]).max()) for k, _, p in messages if k == "terrain") + 1.0
    _compare(expected, _run(map_messages(messages, case, test, res=res), terrain_source="grid_map"),
             slope_tol=SLOPE_TOL_NORMALS, h_max=h_max)


# --- fallbacks ------------------------------------------------------------------------------------
def _one_window(case: int = 1):
    return windowed(bag_messages(case, 1), ((10.0, 11.0),))


def test_a_hole_under_a_wheel_gives_that_wheel_the_support_plane() -> None:
    messages = _one_window()
    expected = _run(messages, terrain_source="support_plane")
    actual = _run(map_messages(messages, 1, 1, res=0.04, hole=1), terrain_source="grid_map")
    assert sum(e.level != UNKNOWN for e in expected) >= len(expected) - 1
    for e, a in zip(expected, actual):
        assert a.level == e.level and a.reason == e.reason
        if e.level == UNKNOWN:
            continue
        assert a.terrain_source == USED_GRID_MAP
        assert a.terrain_notes == ("grid map has no elevation (NaN) under wheel RR: support plane used",)
        # flat ground: the support plane is the ground, so the loads are the plane's
        np.testing.assert_allclose(a.model_input.slope_longitudinal[0, 1], e.model_input.slope_longitudinal[0, 1],
                                   atol=1e-12)
        np.testing.assert_allclose(a.output.margin_per_weight, e.output.margin_per_weight, rtol=0, atol=1e-9)


def test_a_map_in_another_frame_is_unknown_with_the_reason() -> None:
    messages = _one_window()
    results = _run(map_messages(messages, 1, 1, res=0.04, frame_id="map"), terrain_source="grid_map")
    assert all(r.level == UNKNOWN for r in results)
    assert results[-1].reason == ("grid map frame 'map' is not the odometry's frame 'odom' (no tf2 here: the "
                                  "map's header.frame_id must equal the odometry's)")
    # auto refuses it too (a configuration error, not a missing input)
    auto = _run([m for m in map_messages(messages, 1, 1, res=0.04, frame_id="map") if m[0] != "terrain"])
    assert auto[-1].level == UNKNOWN and "not the odometry's frame" in auto[-1].reason


def test_auto_prefers_the_topic_then_the_map_then_the_support_plane() -> None:
    messages = _one_window()
    with_map = map_messages(messages, 1, 1, res=0.04)
    both = sort_messages([m for m in messages if m[0] == "terrain"] + with_map)
    assert {r.terrain_source for r in _run(both) if r.known} == {USED_TOPIC}
    assert {r.terrain_source for r in _run(with_map) if r.known} == {USED_GRID_MAP}
    no_terrain = [m for m in messages if m[0] != "terrain"]
    assert {r.terrain_source for r in _run(no_terrain) if r.known} == {USED_SUPPORT_PLANE}


def test_a_stale_map_is_stale() -> None:
    messages = _one_window()
    with_map = map_messages(messages, 1, 1, res=0.04)
    first = min(s for k, s, _ in with_map if k == "grid_map")
    stale = [m for m in with_map if m[0] != "grid_map" or m[1] == first]
    results = _run(stale, terrain_source="grid_map", terrain_timeout=0.2)
    late = [r for r in results if r.stamp_ns - first > 0.2e9]
    assert late and all(r.level == UNKNOWN and r.reason.startswith("grid_map older than 0.2 s") for r in late)
    # auto: a stale map falls back to the support plane
    assert {r.terrain_source for r in _run(stale, terrain_timeout=0.2) if r.stamp_ns - first > 0.2e9 and r.known} == {
        USED_SUPPORT_PLANE}


def test_evaluate_reads_grid_map_and_odometry_bags(tmp_path: Path) -> None:
    """A bag of /joint_states, /imu/data, /elevation_map and /odom (no /terrain) evaluated: the
    same results as the pipeline fed the same messages."""
    from rover_stability.bag.typestore import typestore
    from rover_stability.tools.evaluate import run_bag

    messages = [m for m in map_messages(_one_window(), 1, 1, res=0.05) if m[0] != "terrain"]
    bag = tmp_path / "map_bag"
    write_map_bag(bag, messages, typestore())
    ev = run_bag(bag, overrides={"terrain_source": "grid_map"})
    expected = _run(messages, terrain_source="grid_map")
    assert len(ev.cycles) == len(expected)
    assert [c.terrain_source for c in ev.cycles if c.known] == [USED_GRID_MAP] * (len(expected) - 1)
    assert [c.reason for c in ev.cycles] == [c.reason for c in expected]
    np.testing.assert_array_equal([c.output.margin_min_per_weight[0] for c in ev.cycles if c.known],
                                  [c.output.margin_min_per_weight[0] for c in expected if c.known])




def test_bad_map_and_odometry_are_unknown_with_the_reason_then_recover() -> None:
    """A malformed map, an odometry with a non-unit quaternion: UNKNOWN with what is wrong (never
    an exception), and the next good messages recover."""
    messages = map_messages(_one_window(), 1, 1, res=0.05)
    maps = sorted(s for k, s, _ in messages if k == "grid_map")
    bad_map, bad_odom = maps[5], maps[10]
    broken = []
    for k, s, p in messages:
        if k == "grid_map" and s == bad_map:
            p = dict(p, length_x=p["length_x"] + 1.0)                 # the data no longer fits
        if k == "odometry" and s == bad_odom:
            p = dict(p, orientation_xyzw=[0.0, 0.0, 0.0, 2.0])
        broken.append((k, s, p))
    results = {r.stamp_ns: r for r in _run(broken, terrain_source="grid_map")}
    assert results[bad_map].level == UNKNOWN
    assert results[bad_map].reason == ("grid map layer 'normal_x' is 48 x 48 cells, the map's length / resolution "
                                       "is 68 x 48")
    assert results[bad_odom].level == UNKNOWN
    assert results[bad_odom].reason == "odometry orientation is not a unit quaternion (|q| = 2.000000)"
    for s in (bad_map, bad_odom):
        nxt = min(t for t in results if t > s)
        assert results[nxt].level != UNKNOWN and results[nxt].terrain_source == USED_GRID_MAP


def test_the_stamp_sync_waits_for_the_map_and_the_odometry() -> None:
    from rover_stability.pipeline.input_stage import MAP_KINDS

    p = StabilityPipeline(params(), PipelineConfig(terrain_source="grid_map"))
    assert set(MAP_KINDS) <= set(p.required_kinds())
    auto = StabilityPipeline(params(), PipelineConfig())
    assert not set(MAP_KINDS) & set(auto.required_kinds())         # a stack without a map never waits
    kind, ns, payload = next(m for m in map_messages(_one_window(), 1, 1, res=0.05) if m[0] == "grid_map")
    auto.feed(kind, ns, payload)
    assert set(MAP_KINDS) <= set(auto.required_kinds())


# --- evaluate's batch == the per-cycle pipeline on map bags -----------------------------------------
def _broken(messages):
    """A malformed map and an odometry with a non-unit quaternion among good ones."""
    maps = sorted(s for k, s, _ in messages if k == "grid_map")
    out = []
    for k, s, p in messages:
        if k == "grid_map" and s == maps[5]:
            p = dict(p, length_x=p["length_x"] + 1.0)
        if k == "odometry" and s == maps[10]:
            p = dict(p, orientation_xyzw=[0.0, 0.0, 0.0, 2.0])
        out.append((k, s, p))
    return out


def _stale(messages):
    first = min(s for k, s, _ in messages if k == "grid_map")
    return [m for m in messages if m[0] != "grid_map" or m[1] == first]


def _map_sets():
    window = _one_window()
    topic = [m for m in window if m[0] == "terrain"]
    with_map = map_messages(window, 1, 1, res=0.05)
    return {
        "map": (with_map, {"terrain_source": "grid_map"}),
        "hole": (map_messages(window, 1, 1, res=0.05, hole=1), {"terrain_source": "grid_map"}),
        "other-frame": (map_messages(window, 1, 1, res=0.05, frame_id="map"), {"terrain_source": "grid_map"}),
        "other-frame-auto": (map_messages(window, 1, 1, res=0.05, frame_id="map"), {}),
        "auto-topic-and-map": (sort_messages(topic + with_map), {}),
        "auto-map": (with_map, {}),
        "stale-map": (_stale(with_map), {"terrain_source": "grid_map", "terrain_timeout": 0.2}),
        "stale-map-auto": (_stale(with_map), {"terrain_timeout": 0.2}),
        "broken": (_broken(with_map), {"terrain_source": "grid_map"}),
        "no-map": ([m for m in window if m[0] != "terrain"], {"terrain_source": "grid_map"}),
    }


MAP_SETS = ("map", "hole", "other-frame", "other-frame-auto", "auto-topic-and-map", "auto-map", "stale-map",
            "stale-map-auto", "broken", "no-map")


@pytest.fixture(scope="module")
def map_sets():
    return _map_sets()


@pytest.mark.parametrize("name", MAP_SETS)
def test_evaluate_batch_equals_the_per_cycle_pipeline_on_map_bags(name: str, map_sets, tmp_path: Path) -> None:
    """evaluate's batch (pipeline/map_stage) gives the per-cycle pipeline's cycles on bags with an
    elevation map and odometry: levels, reasons, the ground each cycle used, the wheels the map
    could not give, every margin bit for bit."""
    from rover_stability.bag.typestore import typestore
    from rover_stability.tools.evaluate import run_bag

    messages, overrides = map_sets[name]
    bag = tmp_path / "bag"
    write_map_bag(bag, messages, typestore())
    batch = run_bag(bag, overrides=overrides, method="batch")
    cycle = run_bag(bag, overrides=overrides, method="cycle")
    assert batch.method == "batch" and batch.batch is not None
    a, e = list(batch.cycles), list(cycle.cycles)
    assert len(a) == len(e) > 15
    for x, y in zip(a, e):
        assert (x.stamp_ns, x.level, x.reason, x.terrain_source, x.terrain_notes, x.lifted_wheels) == (
            y.stamp_ns, y.level, y.reason, y.terrain_source, y.terrain_notes, y.lifted_wheels)
        if y.output is None:
            assert x.output is None
            continue
        for field in ("margin_per_weight", "margin_min_per_weight", "normal_force", "edge_margin_per_weight"):
            np.testing.assert_array_equal(getattr(x.output, field), getattr(y.output, field))
        np.testing.assert_array_equal(x.model_input.ground_height, y.model_input.ground_height)
    levels = {c.level for c in e}
    if name in ("map", "hole", "auto-map", "auto-topic-and-map"):
        assert sum(c.level != UNKNOWN for c in e) >= len(e) - 2
    if name in ("other-frame", "other-frame-auto", "no-map"):
        assert levels == {UNKNOWN}
    if name == "hole":
        assert any(c.terrain_notes for c in a)
    if name == "stale-map-auto":
        assert {c.terrain_source for c in a if c.known} == {USED_GRID_MAP, USED_SUPPORT_PLANE}
