"""Terrain under the wheels from an elevation map (grid_map_msgs/GridMap), pure numpy, no ROS.

An elevation-mapping stack (elevation_mapping, elevation_mapping_cupy, the grid_map tools)
publishes its map as a grid_map_msgs/GridMap; the platform's pose in the map's frame comes from
nav_msgs/Odometry (the pose of base_link, the platform centre). This module turns the two into
the per-wheel terrain of TerrainContact.msg (physical wheel order RF, RR, LF, LR):

* the map (:func:`elevation_map`): grid_map's conventions (grid_map_core/GridMapMath.cpp,
  grid_map_ros/GridMapMsgHelpers.hpp). Each layer is a std_msgs/Float32MultiArray holding the
  (rows, cols) = (length_x, length_y) / resolution storage matrix, column-major when
  layout.dim[0].label is "column_index" (grid_map's default), row-major for "row_index"; the
  storage is a circular buffer: storage index = (map index + start index) mod size, start index
  = (outer_start_index, inner_start_index). Map index (i, j) is the cell centred at
  pose.position + length / 2 - resolution / 2 - (i, j) * resolution: index (0, 0) is the corner at
  +x, +y, i runs towards -x, j towards -y. grid_map maps are aligned with their frame (its
  converter writes the identity orientation and ignores it on reading): a pose turned or tilted
  is refused, not guessed at. Cell values are heights along the frame's z (pose.position.z is not
  added, as grid_map ignores it).
* the wheels (:func:`wheel_terrain`): the contact points under the odometry's pose
  (support_plane.contact_points: the joints and the roll/pitch of the pose; the rim contact
  depends on the longitudinal slope, so slopes and contacts are iterated to a fixed point as for
  the support plane); per wheel the ground height by bilinear interpolation of the elevation
  layer between the four cell centres around the contact, the slopes from the normal layers
  (NORMAL_LAYERS, bilinear, renormalised) when the map has them, else from the least-squares
  plane (support_plane.fit_plane) through the cells whose centres lie within the wheel's
  footprint (FOOTPRINT_CELLS) of the contact. The normal is turned into the model's heading frame
  (yaw of the pose removed) and read as TerrainContact.msg's angles (support_plane.plane_angles).
  A wheel whose cells are NaN or outside the map is not valid (its reason says why); the
  pipeline gives it the support plane.

Arrays: heights (m), slopes (rad), (4,) per cycle or (N, 4) for N poses over one map.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Optional

import numpy as np

from rover_stability.model import frames as fr
from rover_stability.model.attitude import (
    QuaternionError,
    heading,
    quaternion_to_rotation_rep,
    rotate_about_vertical,
    rotation_rep_to_thesis,
    rotation_to_attitude,
)
from rover_stability.model.rover_parameters import RoverParams
from rover_stability.model.support_plane import SupportPlaneError, contact_points, fit_plane, plane_angles

#: Layer names of the surface normal (x, y, z components in the map frame), as
#: elevation_mapping_cupy names them; grid_map_filters' NormalVectorsFilter default prefix
#: "normal_vectors_" is accepted too.
NORMAL_LAYERS: tuple[str, str, str] = ("normal_x", "normal_y", "normal_z")
NORMAL_LAYER_PREFIXES: tuple[str, ...] = ("normal_", "normal_vectors_")
#: The plane fit's footprint: cells whose centres lie within max(wheel radius, this many cells)
#: of the contact point (at least the 3 x 3 cells around it).
FOOTPRINT_CELLS = 1.5
#: Layout labels of grid_map's Float32MultiArray (grid_map_core storageIndexNames).
COLUMN_INDEX, ROW_INDEX = "column_index", "row_index"
#: Fixed point of the contacts and the longitudinal slopes: tolerance (rad; the contact then moves
#: by a4 x 1e-10 m, far below a float32 map's resolution) and iteration cap. Each iteration
#: contracts by about a4 x the surface's curvature (0.13 for 15 cm bumps of 1.5 m wavelength: 9
#: iterations); after the cap the last iteration's slopes stand.
SLOPE_TOLERANCE = 1e-10
MAX_ITERATIONS = 20
#: The largest deviation of the map pose's rotation matrix from the identity accepted (grid_map
#: maps are aligned with their frame).
MAX_MAP_TURN = 1e-6


class GridMapError(ValueError):
    """A GridMap message the monitor cannot use (the reason in the text)."""


@dataclass(frozen=True)
class ElevationMap:
    """One elevation map in map order (circular buffer unwrapped, see the module docstring).

    frame_id: the header's frame; resolution: m per cell; length: (2,) m (x, y);
    center: (2,) m, the map centre in the frame (the map's axes are the frame's);
    elevation: (rows, cols) float64 m, NaN where unknown; normal: (rows, cols, 3) in the map's
    axes, or None when the map has no normal layers; stamp_ns: the header stamp (int ns)."""

    frame_id: str
    resolution: float
    length: np.ndarray
    center: np.ndarray
    elevation: np.ndarray
    normal: Optional[np.ndarray] = None
    stamp_ns: int = 0

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.elevation.shape[0]), int(self.elevation.shape[1]))

    def cell_centers(self) -> np.ndarray:
        """Centres (rows, cols, 2) m in the frame of every cell, map order."""
        rows, cols = self.shape
        i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        local = np.stack([self.length[0] / 2 - self.resolution / 2 - i * self.resolution,
                          self.length[1] / 2 - self.resolution / 2 - j * self.resolution], axis=-1)
        return self.center + local

    def fractional_index(self, points_xy: np.ndarray) -> np.ndarray:
        """Continuous map indices (..., 2) of points (..., 2) in the frame: cell (i, j)'s centre
        is at (i, j)."""
        local = np.asarray(points_xy, dtype=float) - self.center
        return (self.length / 2 - self.resolution / 2 - local) / self.resolution


def _layer_matrix(array: Mapping[str, Any], rows: int, cols: int, name: str) -> np.ndarray:
    """The (rows, cols) storage matrix of one Float32MultiArray (payload: labels, sizes,
    data_offset, data)."""
    labels = [str(x) for x in array["labels"]]
    sizes = [int(x) for x in array["sizes"]]
    data = np.asarray(array["data"], dtype=np.float32).reshape(-1)
    offset = int(array.get("data_offset", 0))
    if len(labels) != 2:
        raise GridMapError(f"grid map layer '{name}' has {len(labels)} dimensions, expected 2")
    order: Literal["C", "F"]
    if labels[0] == COLUMN_INDEX and labels[1] == ROW_INDEX:
        order, shape = "F", (sizes[1], sizes[0])
    elif labels[0] == ROW_INDEX and labels[1] == COLUMN_INDEX:
        order, shape = "C", (sizes[0], sizes[1])
    else:
        raise GridMapError(f"grid map layer '{name}' has layout labels {labels}, expected "
                           f"['{COLUMN_INDEX}', '{ROW_INDEX}'] or ['{ROW_INDEX}', '{COLUMN_INDEX}']")
    if shape != (rows, cols):
        raise GridMapError(f"grid map layer '{name}' is {shape[0]} x {shape[1]} cells, the map's "
                           f"length / resolution is {rows} x {cols}")
    if data.size < offset + rows * cols:
        raise GridMapError(f"grid map layer '{name}' has {data.size - offset} values, expected {rows * cols}")
    return data[offset:offset + rows * cols].reshape(shape, order=order).astype(float)


def elevation_map(*, frame_id: str, stamp_ns: int, resolution: float, length_x: float, length_y: float,
                  position_xy: Sequence[float], orientation_xyzw: Sequence[float], layers: Sequence[str],
                  data: Sequence[Mapping[str, Any]], outer_start_index: int, inner_start_index: int,
                  layer: str) -> ElevationMap:
    """The ElevationMap of one GridMap's fields (pipeline/payloads.py's grid_map payload): `layer`
    as the elevation, the normal layers when present. data: one mapping per layer with 'labels',
    'sizes' (the layout's dims), 'data_offset' and 'data'. Raises GridMapError with the reason."""
    res = float(resolution)
    if not (math.isfinite(res) and res > 0):
        raise GridMapError(f"grid map resolution must be a positive number, got {resolution!r}")
    length = np.array([float(length_x), float(length_y)])
    if not np.all(np.isfinite(length)) or np.any(length < res):
        raise GridMapError(f"grid map length must be at least one cell, got {length.tolist()} m")
    rows, cols = (int(round(v)) for v in length / res)
    names = [str(x) for x in layers]
    if layer not in names:
        raise GridMapError(f"grid map has no layer '{layer}' (grid_map_layer); its layers are {names}")
    if len(data) != len(names):
        raise GridMapError(f"grid map has {len(names)} layer names but {len(data)} data arrays")
    q = np.asarray(orientation_xyzw, dtype=float)
    if not np.all(np.isfinite(q)) or abs(float(np.linalg.norm(q)) - 1.0) > 1e-3:
        raise GridMapError(f"grid map pose orientation is not a unit quaternion: {q.tolist()}")
    R = quaternion_to_rotation_rep(q)
    if np.abs(R - np.eye(3)).max() > MAX_MAP_TURN:
        raise GridMapError(f"grid map pose orientation {q.tolist()} is not the identity: grid_map maps are "
                           "aligned with their frame")
    center = np.asarray(position_xy, dtype=float)[:2]
    if not np.all(np.isfinite(center)):
        raise GridMapError("grid map position is not finite")
    start = np.array([int(outer_start_index), int(inner_start_index)])
    if start[0] >= rows or start[1] >= cols or np.any(start < 0):
        raise GridMapError(f"grid map start index {start.tolist()} outside the {rows} x {cols} buffer")

    def unwrapped(name: str) -> np.ndarray:
        storage = _layer_matrix(data[names.index(name)], rows, cols, name)
        return np.roll(storage, shift=(-int(start[0]), -int(start[1])), axis=(0, 1))

    normal = None
    for prefix in NORMAL_LAYER_PREFIXES:
        wanted = [prefix + axis for axis in "xyz"]
        if all(w in names for w in wanted):
            normal = np.stack([unwrapped(w) for w in wanted], axis=-1)
            break
    return ElevationMap(frame_id=str(frame_id), resolution=res, length=length, center=center,
                        elevation=unwrapped(layer),
                        normal=normal, stamp_ns=int(stamp_ns))


def bilinear(grid: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of grid (rows, cols[, k]) at continuous indices (..., 2) between the
    four cells around each: NaN where one of them is NaN or the point is outside the cell
    centres' lattice. Returns (...[, k])."""
    rows, cols = grid.shape[:2]
    f = np.asarray(index, dtype=float)
    inside = (f[..., 0] >= 0) & (f[..., 0] <= rows - 1) & (f[..., 1] >= 0) & (f[..., 1] <= cols - 1)
    fi = np.where(inside, f[..., 0], 0.0)
    fj = np.where(inside, f[..., 1], 0.0)
    ii = np.clip(np.floor(fi), 0, max(rows - 2, 0)).astype(np.intp)    # a point on the last centre:
    jj = np.clip(np.floor(fj), 0, max(cols - 2, 0)).astype(np.intp)    # the pair before it, weight 1
    a, b = fi - ii, fj - jj
    if grid.ndim == 3:
        a, b = a[..., None], b[..., None]
    i1, j1 = np.minimum(ii + 1, rows - 1), np.minimum(jj + 1, cols - 1)
    v = ((1 - a) * (1 - b) * grid[ii, jj] + a * (1 - b) * grid[i1, jj]
         + (1 - a) * b * grid[ii, j1] + a * b * grid[i1, j1])
    mask = inside[..., None] if grid.ndim == 3 else inside
    return np.where(mask, v, np.nan)


@dataclass(frozen=True)
class MapTerrain:
    """Terrain of N cycles from one map, physical wheel order RF, RR, LF, LR.

    ground_height: (N, 4) m along the map frame's z; slope_longitudinal, slope_lateral: (N, 4)
    rad (TerrainContact.msg); valid: (N, 4) bool, False where the map has no usable cells under
    the wheel (the values are then NaN); reasons: (N, 4) str, why a wheel is not valid ("" when
    it is); contact_points: (N, 4, 3) m, the contacts in the map's frame."""

    ground_height: np.ndarray
    slope_longitudinal: np.ndarray
    slope_lateral: np.ndarray
    valid: np.ndarray
    reasons: np.ndarray
    contact_points: np.ndarray


def pose_attitude(orientation_xyzw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(REP attitudes (N, 3) [roll, pitch, yaw], headings (N,) rad) of base_link orientations
    (N, 4) x, y, z, w in a gravity-aligned frame (raises attitude.QuaternionError)."""
    R = quaternion_to_rotation_rep(np.atleast_2d(np.asarray(orientation_xyzw, dtype=float)))
    return fr.attitude_to_rep(rotation_to_attitude(rotation_rep_to_thesis(R))), heading(R)


def _footprint_slopes(emap: ElevationMap, index: np.ndarray, radius_cells: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plane-fit normals (M, 3) in the map's axes at continuous indices (M, 2), through the finite
    cells whose centres lie within radius_cells of each (NaN cells left out, at least 3 needed);
    (normal, ok (M,) bool, cell counts (M,))."""
    rows, cols = emap.shape
    m = index.shape[0]
    normal = np.full((m, 3), np.nan)
    ok = np.zeros(m, dtype=bool)
    counts = np.zeros(m, dtype=int)
    for k in range(m):
        fi, fj = index[k]
        if not (np.isfinite(fi) and np.isfinite(fj)):
            continue
        i_lo, i_hi = max(int(math.floor(fi - radius_cells)), 0), min(int(math.ceil(fi + radius_cells)), rows - 1)
        j_lo, j_hi = max(int(math.floor(fj - radius_cells)), 0), min(int(math.ceil(fj + radius_cells)), cols - 1)
        if i_lo > i_hi or j_lo > j_hi:                     # the footprint is off the map
            continue
        ii, jj = np.meshgrid(np.arange(i_lo, i_hi + 1), np.arange(j_lo, j_hi + 1), indexing="ij")
        near = (ii - fi) ** 2 + (jj - fj) ** 2 <= radius_cells ** 2
        z = emap.elevation[ii, jj]
        use = near & np.isfinite(z)
        counts[k] = int(use.sum())
        if counts[k] < 3:
            continue
        # the cells in metres in the map's axes, about the contact (x = -i res, y = -j res)
        pts = np.stack([-(ii[use] - fi) * emap.resolution, -(jj[use] - fj) * emap.resolution,
                        z[use] - np.mean(z[use])], axis=-1)
        try:
            _, n = fit_plane(pts[None])
        except SupportPlaneError:
            continue
        normal[k] = n[0]
        ok[k] = True
    return normal, ok, counts


def wheel_terrain(params: RoverParams, emap: ElevationMap, base_position: np.ndarray,
                  base_orientation_xyzw: np.ndarray, joint_position: np.ndarray) -> MapTerrain:
    """The terrain under the four wheels for N poses of base_link over one map.

    base_position: (N, 3) m and base_orientation_xyzw: (N, 4) in the map's frame (the odometry's
    pose); joint_position: (N, 12) rad (frames.JOINTS). See the module docstring. Raises
    attitude.QuaternionError for a bad orientation."""
    pos = np.atleast_2d(np.asarray(base_position, dtype=float))
    q = np.atleast_2d(np.asarray(joint_position, dtype=float))
    att, psi = pose_attitude(base_orientation_xyzw)
    n = q.shape[0]
    radius_cells = max(params.wheel_radius / emap.resolution, FOOTPRINT_CELLS)
    slope = np.zeros((n, 4))
    height = np.full((n, 4), np.nan)
    normal = np.full((n, 4, 3), np.nan)
    valid = np.zeros((n, 4), dtype=bool)
    world = np.zeros((n, 4, 3))
    counts = np.zeros((n, 4), dtype=int)
    for _ in range(MAX_ITERATIONS):
        c = contact_points(params, q, att, slope)                           # (N, 4, 3) heading frame
        world = pos[:, None, :] + rotate_about_vertical(c, -psi[:, None])   # in the map's frame
        index = emap.fractional_index(world[..., :2])
        height = bilinear(emap.elevation, index)
        if emap.normal is not None:
            nm = bilinear(emap.normal, index)
            norm = np.linalg.norm(nm, axis=-1, keepdims=True)
            with np.errstate(invalid="ignore", divide="ignore"):
                nm = nm / norm
            ok_n = np.isfinite(nm).all(axis=-1) & (nm[..., 2] > 0)
        else:
            flat_n, ok_flat, flat_counts = _footprint_slopes(emap, index.reshape(-1, 2), radius_cells)
            nm, ok_n, counts = flat_n.reshape(n, 4, 3), ok_flat.reshape(n, 4), flat_counts.reshape(n, 4)
        # the map's (the frame's) axes -> the heading frame
        normal = rotate_about_vertical(nm, psi[:, None])
        valid = np.isfinite(height) & ok_n
        long_new = np.where(valid, np.arcsin(np.clip(normal[..., 0], -1.0, 1.0)), slope)
        change = np.abs(long_new - slope)
        slope = long_new
        if not np.any(change > SLOPE_TOLERANCE):
            break
    long, lat = plane_angles(np.where(valid[..., None], normal, [0.0, 0.0, 1.0]).reshape(-1, 3))
    long, lat = long.reshape(n, 4), lat.reshape(n, 4)
    reasons = np.full((n, 4), "", dtype=object)
    index = emap.fractional_index(world[..., :2])
    rows, cols = emap.shape
    outside = ~((index[..., 0] >= 0) & (index[..., 0] <= rows - 1) & (index[..., 1] >= 0)
                & (index[..., 1] <= cols - 1))
    for k, w in np.argwhere(~valid):
        label = fr.WHEELS[w].upper()
        if outside[k, w]:
            reasons[k, w] = f"wheel {label} is outside the grid map"
        elif not np.isfinite(height[k, w]):
            reasons[k, w] = f"grid map has no elevation (NaN) under wheel {label}"
        elif emap.normal is not None:
            reasons[k, w] = f"grid map has no normal (NaN) under wheel {label}"
        else:
            reasons[k, w] = (f"grid map has {counts[k, w]} known cells under wheel {label}'s footprint, "
                             "too few for its slopes")
    nan = np.where(valid, 0.0, np.nan)
    return MapTerrain(ground_height=height + nan, slope_longitudinal=long + nan, slope_lateral=lat + nan,
                      valid=valid, reasons=reasons, contact_points=world)


__all__ = ["NORMAL_LAYERS", "ElevationMap", "GridMapError", "MapTerrain", "QuaternionError", "bilinear",
           "elevation_map", "pose_attitude", "wheel_terrain"]
