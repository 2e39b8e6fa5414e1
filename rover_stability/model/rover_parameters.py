"""Rover parameters: loading, defaults from the thesis (Dynamics.m, Appendix C), validation.

One leg's chain has five links: 0 platform, 1 differential, 2 conjunctional, 3 shoulder,
4 wheel; joints 1..4 (theta1 differential, theta2 conjunctional, theta3 shoulder, theta4 wheel).
The rover has one platform, two differential and two conjunctional links (one per side,
shared by the front and rear legs of that side), four shoulders and four wheels.
"""
from __future__ import annotations

import copy
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rover_stability.model.frames import JOINTS


class ParameterError(ValueError):
    """A rover parameter file is missing a key or holds a value that cannot be right."""


@dataclass(frozen=True)
class RoverParams:
    """Rover parameters in SI units, thesis DH conventions.

    Attributes (shapes):
      gravity: g (m/s^2), gravity acts along -x_U.
      d, a, alpha: (4,) DH offsets (m), lengths (m), twists (rad) of joints 1..4.
      theta_offset: (4,) joint angle offsets (rad): theta3 + pi in the thesis.
      masses: (5,) link masses m0..m4 (kg).
      rc: (5, 3) centre of mass of each link in its own DH frame (m).
      inertia: (5, 3, 3) inertia tensor of each link about its centre of mass, in its DH frame.
      joint_limits: (12, 2) [lower, upper] of each joint in frames.JOINTS order (rad; -inf, +inf
        for a continuous joint, the wheels): RoverModel refuses samples outside them.
    """

    name: str
    gravity: float
    d: np.ndarray
    a: np.ndarray
    alpha: np.ndarray
    theta_offset: np.ndarray
    masses: np.ndarray
    rc: np.ndarray
    inertia: np.ndarray
    platform_half_length: float
    platform_half_thickness: float
    joint_limits: np.ndarray = field(default_factory=lambda: continuous_joint_limits())
    total_mass: float = field(init=False)

    def __post_init__(self) -> None:
        m = self.masses
        object.__setattr__(self, "total_mass", float(m[0] + 2 * (m[1] + m[2]) + 4 * (m[3] + m[4])))

    @property
    def weight(self) -> float:
        """Weight of the whole rover (N)."""
        return self.total_mass * self.gravity

    @property
    def wheel_radius(self) -> float:
        return float(self.a[3])


def continuous_joint_limits() -> np.ndarray:
    """(12, 2) limits of twelve continuous joints: [-inf, +inf] each."""
    return np.tile([-np.inf, np.inf], (len(JOINTS), 1))


def joint_limits_from_dict(raw: Any) -> np.ndarray:
    """(12, 2) joint limits (frames.JOINTS order) from the YAML mapping `rover.joint_limits`:
    joint name -> [lower, upper] (rad) or null (continuous). Every joint must be listed."""
    where = "rover.joint_limits"
    if not isinstance(raw, Mapping):
        raise ParameterError(f"'{where}' must map each joint of {list(JOINTS)} to [lower, upper] or null")
    unknown = sorted(set(raw) - set(JOINTS))
    if unknown:
        raise ParameterError(f"'{where}' names unknown joints {unknown}; the joints are {list(JOINTS)}")
    out = continuous_joint_limits()
    for i, name in enumerate(JOINTS):
        value = _need(raw, name, where + ".")
        if value is None:
            continue
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise ParameterError(f"'{where}.{name}' must be [lower, upper] (rad) or null, got {value!r}")
        lo, hi = (_number(v, f"{where}.{name}") for v in value)
        if not lo < hi:
            raise ParameterError(f"'{where}.{name}': lower limit {lo} must be below upper limit {hi}")
        out[i] = lo, hi
    return out


def _need(mapping: Mapping[str, Any], key: str, where: str) -> Any:
    if not isinstance(mapping, Mapping) or key not in mapping:
        raise ParameterError(f"missing key '{where}{key}'")
    return mapping[key]


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"'{where}' must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"'{where}' must be finite, got {value!r}")
    return v


def thesis_centres_of_mass(d1: float, d2: float, a3: float, a4: float) -> np.ndarray:
    """Centres of mass per Dynamics.m, (5, 3) in each link's DH frame (m)."""
    return np.array([
        [0.0, 0.0, 0.0],
        [0.0, 0.5 * d1, 0.0],
        [0.0, 0.0, -0.5 * d2],
        [-0.5 * a3, 0.0, 0.0],
        [-a4, 0.0, 0.0],
    ])


def thesis_inertias(masses: np.ndarray, d1: float, d2: float, a3: float, a4: float,
                    half_length: float, half_thickness: float,
                    wheel_inner_radius: float, wheel_density: float) -> np.ndarray:
    """Inertia tensors per Dynamics.m / Appendix C, (5, 3, 3) about each centre of mass.

    Platform: box of half-dimensions (b, a, d1) along (x, y, z) (x up): (m0/3) diag(a^2+d1^2,
    b^2+d1^2, a^2+b^2). Differential: rod along y1; conjunctional: rod along z2 (massless here);
    shoulder: rod along x3. Wheel: an annulus (outer a4, inner radius, areal density), the
    outer disc's inertia minus the inner disc's, diag(1/4, 1/4, 1/2) m r^2.
    """
    m0, m1, m2, m3, _ = masses
    a, b = half_length, half_thickness
    i0 = (m0 / 3.0) * np.diag([a * a + d1 * d1, b * b + d1 * d1, a * a + b * b])
    i1 = (m1 * d1 * d1 / 12.0) * np.diag([1.0, 0.0, 1.0])
    i2 = (m2 * d2 * d2 / 12.0) * np.diag([1.0, 1.0, 0.0])
    i3 = (m3 * a3 * a3 / 12.0) * np.diag([0.0, 1.0, 1.0])
    m_ex = wheel_density * math.pi * a4 * a4
    m_in = wheel_density * math.pi * wheel_inner_radius ** 2
    disc = np.diag([0.25, 0.25, 0.5])
    i4 = (m_ex * a4 * a4) * disc - (m_in * wheel_inner_radius ** 2) * disc
    return np.stack([i0, i1, i2, i3, i4])


def params_from_dict(doc: Mapping[str, Any]) -> RoverParams:
    """Build and validate RoverParams from a parsed YAML document (top key `rover`)."""
    r = _need(doc, "rover", "")
    g = _number(_need(r, "gravity", "rover."), "rover.gravity")
    if g <= 0:
        raise ParameterError(f"'rover.gravity' must be positive, got {g}")
    dh = _need(r, "dh", "rover.")
    d1 = _number(_need(dh, "d1", "rover.dh."), "rover.dh.d1")
    a3 = _number(_need(dh, "a3", "rover.dh."), "rover.dh.a3")
    a4 = _number(_need(dh, "a4", "rover.dh."), "rover.dh.a4")
    for key, val in (("d1", d1), ("a3", a3), ("a4", a4)):
        if val <= 0:
            raise ParameterError(f"'rover.dh.{key}' must be positive, got {val}")
    alpha_raw = _need(dh, "alpha", "rover.dh.")
    if not isinstance(alpha_raw, (list, tuple)) or len(alpha_raw) != 4:
        raise ParameterError(f"'rover.dh.alpha' must be a list of 4 twists, got {alpha_raw!r}")
    alpha = np.array([_number(x, f"rover.dh.alpha[{i}]") for i, x in enumerate(alpha_raw)])
    off3 = _number(_need(dh, "theta3_offset", "rover.dh."), "rover.dh.theta3_offset")
    ms = _need(r, "masses", "rover.")
    masses = np.array([_number(_need(ms, f"m{i}", "rover.masses."), f"rover.masses.m{i}") for i in range(5)])
    for i, m in enumerate(masses):
        if m < 0:
            raise ParameterError(f"'rover.masses.m{i}' must not be negative, got {m}")
    plat = _need(r, "platform", "rover.")
    half_length = _number(_need(plat, "half_length", "rover.platform."), "rover.platform.half_length")
    half_thickness = _number(_need(plat, "half_thickness", "rover.platform."), "rover.platform.half_thickness")
    wheel = _need(r, "wheel", "rover.")
    outer = _number(_need(wheel, "outer_radius", "rover.wheel."), "rover.wheel.outer_radius")
    inner = _number(_need(wheel, "inner_radius", "rover.wheel."), "rover.wheel.inner_radius")
    density = _number(_need(wheel, "density", "rover.wheel."), "rover.wheel.density")
    if abs(outer - a4) > 1e-12:
        raise ParameterError(f"'rover.wheel.outer_radius' ({outer}) must equal 'rover.dh.a4' ({a4})")
    if not 0 <= inner < outer:
        raise ParameterError(f"'rover.wheel.inner_radius' must be in [0, outer_radius), got {inner}")
    if density < 0 or half_length <= 0 or half_thickness <= 0:
        raise ParameterError("'rover.wheel.density' must be >= 0 and platform half sizes > 0")
    d2 = 0.0
    rc_raw = r.get("centres_of_mass")
    if rc_raw is None:
        rc = thesis_centres_of_mass(d1, d2, a3, a4)
    else:
        rc = np.asarray(rc_raw, dtype=float)
        if rc.shape != (5, 3) or not np.all(np.isfinite(rc)):
            raise ParameterError(f"'rover.centres_of_mass' must be 5 finite 3-vectors, got shape {rc.shape}")
    in_raw = r.get("inertias")
    if in_raw is None:
        inertia = thesis_inertias(masses, d1, d2, a3, a4, half_length, half_thickness, inner, density)
    else:
        inertia = np.asarray(in_raw, dtype=float)
        if inertia.shape != (5, 3, 3) or not np.all(np.isfinite(inertia)):
            raise ParameterError(f"'rover.inertias' must be 5 finite 3x3 matrices, got shape {inertia.shape}")
    for i in range(5):
        inn = inertia[i]
        if not np.allclose(inn, inn.T, atol=1e-12):
            raise ParameterError(f"'rover.inertias[{i}]' is not symmetric")
        if np.linalg.eigvalsh(inn).min() < -1e-12:
            raise ParameterError(f"'rover.inertias[{i}]' is not positive semi-definite")
    total = masses[0] + 2 * (masses[1] + masses[2]) + 4 * (masses[3] + masses[4])
    if total <= 0:
        raise ParameterError("the rover's total mass must be positive (zero weight)")
    limits_raw = r.get("joint_limits")
    limits = continuous_joint_limits() if limits_raw is None else joint_limits_from_dict(limits_raw)
    return RoverParams(
        name=str(r.get("name", "rover")), gravity=g, joint_limits=limits,
        d=np.array([d1, 0.0, 0.0, 0.0]), a=np.array([0.0, 0.0, a3, a4]), alpha=alpha,
        theta_offset=np.array([0.0, 0.0, off3, 0.0]), masses=masses, rc=rc, inertia=inertia,
        platform_half_length=half_length, platform_half_thickness=half_thickness,
    )


def default_config_path() -> Path:
    """config/rover.yaml: from the source tree, else from the installed share/ directory."""
    here = Path(__file__).resolve().parent
    candidates = [here.parent.parent / "config" / "rover.yaml"]
    import sys
    candidates.append(Path(sys.prefix) / "share" / "rover_stability" / "config" / "rover.yaml")
    for c in candidates:
        if c.is_file():
            return c
    raise ParameterError("config/rover.yaml not found (looked in: " + ", ".join(map(str, candidates)) + ")")


def load_params(path: str | Path | None = None, gravity: float | None = None) -> RoverParams:
    """Load rover parameters from a YAML file (default config/rover.yaml).

    `gravity` overrides the file's value (e.g. 9.81 for Earth). The file is read on every call
    (an edited file counts); its parse and validation (~1 ms) are remembered by path, text and
    gravity, and every call gets its own copy (the arrays are never shared between callers).
    """
    p = Path(path) if path is not None else default_config_path()
    try:
        text = p.read_text()
    except FileNotFoundError as exc:
        raise ParameterError(f"rover parameter file not found: {p}") from exc
    return copy.deepcopy(_params_from_text(str(p), text, gravity))


@functools.lru_cache(maxsize=16)
def _params_from_text(path: str, text: str, gravity: float | None) -> RoverParams:
    """load_params of the file `path` holding `text` (cached: not to be changed, load_params copies)."""
    import yaml  # PyYAML: config files are YAML (ROS params files too)

    try:
        doc = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))  # libyaml: faster
    except yaml.YAMLError as exc:
        raise ParameterError(f"rover parameter file {path} is not valid YAML: {exc}") from exc
    if gravity is not None:
        doc = dict(doc)
        doc["rover"] = dict(doc["rover"], gravity=gravity)
    try:
        return params_from_dict(doc)
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from exc
