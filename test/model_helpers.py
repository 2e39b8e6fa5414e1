"""Shared helpers for the model tests (pure numpy, no ROS)."""
from __future__ import annotations

import functools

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
