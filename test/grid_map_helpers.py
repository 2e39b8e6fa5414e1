"""Elevation maps for the tests, written from grid_map's documented conventions (not from the
sampler): grid_map_core/GridMapMath.cpp (cell (i, j) of the map at centre + length/2 - res/2 -
(i, j) res, index (0, 0) at +x +y), the circular buffer (storage index = (index + start) mod
size) and grid_map_ros's Float32MultiArray (dim[0] "column_index" of size cols, dim[1]
"row_index" of size rows, the storage matrix column-major).

The thesis surfaces define the ground only per wheel (a height and two angles under each wheel,
scenarios/surfaces.py), so their map holds around each wheel's contact point the wheel's tangent
plane of that ground: every cell belongs to the wheel whose contact is nearest, its height is that
wheel's plane at the cell centre, its normal the plane's normal.
"""
from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rover_stability.bag import bag_io
from rover_stability.model import frames as fr
from rover_stability.model.attitude import rotate_about_vertical
from rover_stability.model.rover_parameters import load_params
from rover_stability.model.support_plane import contact_points
from rover_stability.pipeline.grid_map_terrain import pose_attitude
from rover_stability.pipeline.stability_pipeline import sort_messages
from rover_stability.scenarios.thesis_scenarios import get_scenario

REPO_ROOT = Path(__file__).resolve().parents[1]


def map_shape(length: Sequence[float], resolution: float) -> tuple[int, int]:
    return int(round(length[0] / resolution)), int(round(length[1] / resolution))


def cell_centers(center: Sequence[float], length: Sequence[float], resolution: float) -> np.ndarray:
    """(rows, cols, 2): the centre of map cell (i, j) in the frame (an unturned map)."""
    rows, cols = map_shape(length, resolution)
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    x = center[0] + length[0] / 2 - resolution / 2 - i * resolution
    y = center[1] + length[1] / 2 - resolution / 2 - j * resolution
    return np.stack([x, y], axis=-1)


def snapped_center(position_xy: Sequence[float], resolution: float) -> np.ndarray:
    """A map centre following the rover on the cell lattice (grid_map's move() shifts by whole
    cells): the position rounded to a multiple of the resolution."""
    return np.round(np.asarray(position_xy, dtype=float)[:2] / resolution) * resolution


def start_index(center: Sequence[float], resolution: float, shape: tuple[int, int]) -> tuple[int, int]:
    """The buffer start index of a map that moved from the origin to `center` by whole cells
    (grid_map: moving by +k cells along x shifts the start index by -k along i)."""
    k = np.round(np.asarray(center, dtype=float) / resolution).astype(int)
    return int((-k[0]) % shape[0]), int((-k[1]) % shape[1])


def layer_array(unwrapped: np.ndarray, start: tuple[int, int], *, row_major: bool = False) -> dict[str, Any]:
    """One layer's Float32MultiArray payload (as pipeline/payloads.py hands it) from its values in
    map order (rows, cols): the circular buffer's storage, column-major as grid_map_ros writes it."""
    storage = np.roll(np.asarray(unwrapped, dtype=np.float32), shift=start, axis=(0, 1))
    rows, cols = storage.shape
    if row_major:
        return {"labels": ["row_index", "column_index"], "sizes": [rows, cols], "data_offset": 0,
                "data": storage.ravel(order="C")}
    return {"labels": ["column_index", "row_index"], "sizes": [cols, rows], "data_offset": 0,
            "data": storage.ravel(order="F")}


def grid_map_payload(layers: dict[str, np.ndarray], *, center: Sequence[float], length: Sequence[float],
                     resolution: float, start: tuple[int, int] = (0, 0), frame_id: str = "odom",
                     row_major: bool = False) -> dict[str, Any]:
    """The pipeline payload of a GridMap (InputStage.on_grid_map's keyword arguments) holding the
    given layers (each (rows, cols) in map order)."""
    return {"frame_id": frame_id, "resolution": float(resolution), "length_x": float(length[0]),
            "length_y": float(length[1]), "position_xy": [float(center[0]), float(center[1])],
            "orientation_xyzw": [0.0, 0.0, 0.0, 1.0], "layers": list(layers),
            "data": [layer_array(v, start, row_major=row_major) for v in layers.values()],
            "outer_start_index": int(start[0]), "inner_start_index": int(start[1])}


def field_layers(fn: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]],
                 centers: np.ndarray, *, normals: bool) -> dict[str, np.ndarray]:
    """Layers of a surface z = fn(x, y) given as (z, dz/dx, dz/dy) at the cell centres."""
    z, gx, gy = fn(centers[..., 0], centers[..., 1])
    out = {"elevation": z}
    if normals:
        norm = np.sqrt(1.0 + gx ** 2 + gy ** 2)
        out.update(normal_x=-gx / norm, normal_y=-gy / norm, normal_z=1.0 / norm)
    return out


def slope_normal(slope_longitudinal: np.ndarray, slope_lateral: np.ndarray) -> np.ndarray:
    """TerrainContact.msg's normal Rx(lateral) Ry(longitudinal) z (..., 3), by hand."""
    bz, by = np.asarray(slope_longitudinal, float), np.asarray(slope_lateral, float)
    return np.stack([np.sin(bz), -np.sin(by) * np.cos(bz), np.cos(by) * np.cos(bz)], axis=-1)


def tangent_patch_layers(centers: np.ndarray, contacts_xy: np.ndarray, height: np.ndarray,
                         slope_longitudinal: np.ndarray, slope_lateral: np.ndarray, heading: float = 0.0,
                         *, normals: bool = True) -> dict[str, np.ndarray]:
    """The thesis ground of one cycle as layers: cell -> the wheel with the nearest contact
    (contacts_xy (4, 2) in the frame), its tangent plane through (contact, height) with the
    wheel's angles (heading frame, turned into the frame by -heading)."""
    n_h = slope_normal(slope_longitudinal, slope_lateral)                    # (4, 3) heading frame
    n_w = rotate_about_vertical(n_h, -heading)                                # (4, 3) the frame
    d = np.linalg.norm(centers[..., None, :] - contacts_xy, axis=-1)          # (rows, cols, 4)
    w = np.argmin(d, axis=-1)
    n = n_w[w]
    gx, gy = -n[..., 0] / n[..., 2], -n[..., 1] / n[..., 2]
    rel = centers - contacts_xy[w]
    z = height[w] + gx * rel[..., 0] + gy * rel[..., 1]
    out = {"elevation": z}
    if normals:
        out.update(normal_x=n[..., 0], normal_y=n[..., 1], normal_z=n[..., 2])
    return out


# --- the thesis bags as maps ---------------------------------------------------------------------
def moved_map(layers_fn, pos: np.ndarray, *, res: float, length=(2.4, 2.4), frame_id: str = "odom",
              row_major: bool = False) -> dict:
    """A map following the rover (centre on the cell lattice, the buffer's start index as if it
    had moved there from the origin) with the layers of layers_fn(cell centres)."""
    center = snapped_center(pos, res)
    start = start_index(center, res, map_shape(length, res))
    return grid_map_payload(layers_fn(cell_centers(center, length, res)), center=center, length=length,
                            resolution=res, start=start, frame_id=frame_id, row_major=row_major)



#: The stretches of each bag evaluated in the default selection (s after its start).
WINDOWS_S = ((0.0, 0.5), (99.75, 100.25), (199.5, 200.0))


def windowed(messages, windows=WINDOWS_S):
    t0 = min(m[1] for m in messages)
    keep = []
    for m in messages:
        t = (m[1] - t0) * 1e-9
        if any(a <= t <= b for a, b in windows):
            keep.append(m)
    return keep



def map_messages(messages, case: int, test: int, *, res: float, normals: bool = True,
                 frame_id: str = "odom", hole: int | None = None, hole_from_ns: int = 0):
    """The bag's messages with each TerrainContact replaced by a GridMap of the thesis surface (the
    wheels' tangent planes, grid_map_helpers) and the scenario's odometry: base_link moving along
    its heading by the scenario's travel 0.5 vv t^2, its orientation the IMU's. hole: a wheel
    index -> NaN cells within 2.5 cells of that wheel's contact (in the maps stamped at or after
    hole_from_ns)."""
    vv = get_scenario(case, test).vv
    t0 = min(m[1] for m in messages)
    imu_q = None
    out = []
    joint_states = {s: p for k, s, p in messages if k == "joint_states"}
    for kind, ns, payload in messages:
        if kind == "imu":
            imu_q = np.asarray(payload["orientation_xyzw"], dtype=float)
            out.append((kind, ns, payload))
            continue
        if kind == "joint_states":
            out.append((kind, ns, payload))
            continue
        # terrain: the joints of this step (bags write imu, terrain, joint_states per step)
        js = joint_states[ns]
        index = {n: i for i, n in enumerate(js["names"])}
        joints = np.asarray(js["position"], dtype=float)[[index[j] for j in fr.JOINTS]]
        assert imu_q is not None
        t = (ns - t0) * 1e-9
        att, psi = pose_attitude(imu_q)
        travel = 0.5 * vv * t ** 2
        pos = np.array([0.0, 0.0, 3.5]) + rotate_about_vertical(np.array([travel, 0.0, 0.0]), -psi[0])
        slope_long = np.asarray(payload["slope_longitudinal"], dtype=float)
        rel = contact_points(load_params(), joints[None], att, slope_long[None])[0]
        cp = pos + rotate_about_vertical(rel, -psi[0])

        def layers(c, payload=payload, cp=cp, psi=float(psi[0]), hole=hole if ns >= hole_from_ns else None):
            out_layers = tangent_patch_layers(c, cp[:, :2], np.asarray(payload["ground_height"], float),
                                              np.asarray(payload["slope_longitudinal"], float),
                                              np.asarray(payload["slope_lateral"], float), psi, normals=normals)
            if hole is not None:
                d = np.linalg.norm(c - cp[hole, :2], axis=-1)
                for name in out_layers:
                    out_layers[name] = np.where(d < 2.5 * res, np.nan, out_layers[name])
            return out_layers

        out.append(("grid_map", ns, moved_map(layers, pos, res=res, frame_id=frame_id)))
        out.append(("odometry", ns, {"frame_id": "odom", "position": pos, "orientation_xyzw": imu_q}))
    return sort_messages(out)


@functools.cache
def bag_messages(case: int, test: int) -> list:
    """The bag's input messages (the tests build new lists and payloads, never change these)."""
    return bag_io.read_input_arrays(REPO_ROOT / "bags" / "thesis" / f"case{case:02d}_test{test}").pipeline_messages()


def hints_contact(messages):
    """The messages with every TerrainContact hint CONTACT: what a map can say. (The thesis's
    step, cases 5 and 6, lifts one wheel by its hint alone, at zero clearance: no map can.)"""
    return [(k, s, dict(p, contact_hint=np.ones(4, np.uint8)) if k == "terrain" else p) for k, s, p in messages]



def write_map_bag(path: Path, messages, store, log_ns=None) -> None:
    """A rosbag2 MCAP bag of pipeline messages (joint states, IMU and terrain from their payloads,
    the map and odometry as GridMap and Odometry; a topic only for the kinds present), through
    rosbags; log time = header stamp, or log_ns (one per message)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from rover_stability.pipeline.stamps import split_ns

    T = store.types

    def header(ns, frame):
        sec, nsec = split_ns(ns)
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame)

    def vec(x):
        return T["geometry_msgs/msg/Vector3"](x=float(x[0]), y=float(x[1]), z=float(x[2]))

    def quat(q):
        return T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    def pose(p, q):
        return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]),
                                                                                z=float(p[2])), orientation=quat(q))

    def encode(kind, ns, p):
        if kind == "joint_states":
            return T["sensor_msgs/msg/JointState"](header=header(ns, ""), name=list(p["names"]),
                                                   position=np.asarray(p["position"], float),
                                                   velocity=np.asarray(p["velocity"], float), effort=np.zeros(0))
        if kind == "imu":
            cov = np.zeros(9)
            return T["sensor_msgs/msg/Imu"](header=header(ns, "base_link"), orientation=quat(p["orientation_xyzw"]),
                                            orientation_covariance=cov,
                                            angular_velocity=vec(p["angular_velocity_body"]),
                                            angular_velocity_covariance=cov,
                                            linear_acceleration=vec(p["linear_acceleration_body"]),
                                            linear_acceleration_covariance=cov)
        if kind == "terrain":
            return T["rover_stability_msgs/msg/TerrainContact"](
                header=header(ns, "odom"), ground_height=np.asarray(p["ground_height"], float),
                slope_longitudinal=np.asarray(p["slope_longitudinal"], float),
                slope_lateral=np.asarray(p["slope_lateral"], float),
                contact_hint=np.asarray(p["contact_hint"], np.uint8))
        if kind == "odometry":
            return T["nav_msgs/msg/Odometry"](
                header=header(ns, p["frame_id"]), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(p["position"], p["orientation_xyzw"]),
                                                               covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=vec([0, 0, 0]), angular=vec([0, 0, 0])),
                    covariance=np.zeros(36)))
        arrays = [T["std_msgs/msg/Float32MultiArray"](
            layout=T["std_msgs/msg/MultiArrayLayout"](dim=[T["std_msgs/msg/MultiArrayDimension"](
                label=lab, size=int(sz), stride=int(st)) for lab, sz, st in zip(
                    a["labels"], a["sizes"], (a["sizes"][0] * a["sizes"][1], a["sizes"][1]))], data_offset=0),
            data=np.asarray(a["data"], np.float32)) for a in p["data"]]
        info = T["grid_map_msgs/msg/GridMapInfo"](resolution=p["resolution"], length_x=p["length_x"],
                                                  length_y=p["length_y"],
                                                  pose=pose([*p["position_xy"], 0.0], p["orientation_xyzw"]))
        return T["grid_map_msgs/msg/GridMap"](header=header(ns, p["frame_id"]), info=info, layers=list(p["layers"]),
                                              basic_layers=["elevation"], data=arrays,
                                              outer_start_index=p["outer_start_index"],
                                              inner_start_index=p["inner_start_index"])

    kinds = {k for k, _, _ in messages}
    topics = {k: v for k, v in {**bag_io.INPUT_TOPICS, **bag_io.MAP_TOPICS}.items() if k in kinds}
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {k: writer.add_connection(t, m, typestore=store) for k, (t, m) in topics.items()}
        for i, (kind, ns, p) in enumerate(messages):
            log = ns if log_ns is None else int(log_ns[i])
            writer.write(conns[kind], log, store.serialize_cdr(encode(kind, ns, p), topics[kind][1]))
