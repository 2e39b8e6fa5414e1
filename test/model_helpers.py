"""Shared helpers for the model tests (pure numpy, no ROS)."""
from __future__ import annotations

import functools
import math

import numpy as np

from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel
from rover_stability.model.rover_parameters import RoverParams, load_params
from rover_stability.scenarios.thesis_scenarios import ScenarioSeries, generate, get_scenario


@functools.cache
def params() -> RoverParams:
    return load_params()


@functools.cache
def scenario(case: int, test: int, rate: float = 1.0) -> ScenarioSeries:
    return generate(get_scenario(case, test), params(), rate)


@functools.cache
def run(case: int, test: int, convention: str, rate: float = 1.0) -> tuple[ScenarioSeries, ModelOutput]:
    s = scenario(case, test, rate)
    return s, RoverModel(params(), convention).evaluate(s.model_input())


def intervals(mask: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    """Closed intervals [t_start, t_end] where mask holds."""
    out: list[tuple[float, float]] = []
    start = None
    for i, m in enumerate(mask):
        if m and start is None:
            start = float(t[i])
        if not m and start is not None:
            out.append((start, float(t[i - 1])))
            start = None
    if start is not None:
        out.append((start, float(t[-1])))
    return out


def static_input(theta3_physical_deg: tuple[float, float, float, float] = (45, -45, -45, 45),
                 n: int = 1) -> ModelInput:
    """A rover at rest on flat ground (height 0): shoulders in physical order RF, RR, LF, LR
    (Conf_0 by default: the thesis's RF = physical LF at -45 deg), IMU level."""
    q = np.zeros((n, 12))
    q[:, 4:8] = np.radians(theta3_physical_deg)
    z4 = np.zeros((n, 4))
    return ModelInput(q, np.zeros((n, 12)), np.zeros((n, 12)), z4, z4, z4, np.zeros((n, 4), np.uint8),
                      attitude=np.zeros((n, 3)), angular_velocity=np.zeros((n, 3)),
                      angular_acceleration=np.zeros((n, 3)), linear_acceleration=np.zeros((n, 3)))


def _share(x: np.ndarray) -> np.ndarray:
    """Front and rear legs of a side share θ1, θ2 (and their rates)."""
    x = x.copy()
    x[..., 1, :2] = x[..., 0, :2]
    x[..., 3, :2] = x[..., 2, :2]
    return x


def random_states(n: int, seed: int) -> dict[str, np.ndarray]:
    """Seeded non-symmetric joint sets (thesis legs), attitudes, rates, accelerations, slopes and
    contact forces: the random states of the Pinocchio cross-checks (test_pinocchio, test_urdf)."""
    rng = np.random.default_rng(seed)
    q = np.empty((n, 4, 4))
    q[..., 0] = rng.uniform(-0.6, 0.6, (n, 4))
    q[..., 1] = rng.uniform(-0.6, 0.6, (n, 4))
    q[..., 2] = rng.uniform(-math.pi, math.pi, (n, 4))
    q[..., 3] = rng.uniform(-math.pi, math.pi, (n, 4))
    return {
        "attitude": np.stack([rng.uniform(-math.pi, math.pi, n), rng.uniform(-0.8, 0.8, n),
                              rng.uniform(-0.8, 0.8, n)], axis=-1),
        "omega0": rng.normal(0.0, 1.0, (n, 3)),
        "omega0_dot": rng.normal(0.0, 2.0, (n, 3)),
        "a0": rng.normal(0.0, 3.0, (n, 3)),
        "q": _share(q),
        "qd": _share(rng.normal(0.0, 2.0, (n, 4, 4)) * np.array([1, 1, 1, 10.0])),  # wheels spin fast
        "qdd": _share(rng.normal(0.0, 3.0, (n, 4, 4))),
        "slope": rng.uniform(-0.5, 0.5, (n, 4)),
        "f_contact": rng.normal(0.0, 15.0, (n, 4, 3)) + np.array([10.0, 0.0, 0.0]),
    }
