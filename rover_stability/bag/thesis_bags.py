"""The thesis scenarios (scenarios.list_scenarios: ten menu cases, three tests each) as input
bags: ``<out>/caseNN_testK/`` (rosbag2 MCAP, see :mod:`rover_stability.bag.bag_io`) plus
``<out>/index.yaml`` describing every bag.

Deterministic: the same arguments give bags with identical decoded content (the scenario clock
starts at the fixed :data:`bagio.SCENARIO_EPOCH_NS`; nothing depends on wall time).
The whole folder is built next to `out` and renamed into place at the end.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rover_stability.bag import bag_io as bagio
from rover_stability.model.rover_parameters import RoverParams, load_params
from rover_stability.pipeline.input_stage import STEP_ORDER
from rover_stability.scenarios.thesis_scenarios import ScenarioSeries, ScenarioSpec, generate, list_scenarios

#: Default sample rate (Hz) of the committed bags (bags/thesis): 30 bags x 200 s stay ~ 10 MB.
DEFAULT_RATE_HZ = 20.0
INDEX_NAME = "index.yaml"


def slice_series(series: ScenarioSeries, start: float | None, end: float | None) -> ScenarioSeries:
    """The samples of a series with start <= t <= end (s, scenario clock; None = unbounded).
    Times keep the scenario clock (a slice from 100 s starts at t = 100 s)."""
    t = series.t
    keep = np.ones(len(t), dtype=bool)
    if start is not None:
        keep &= t >= start - 1e-12
    if end is not None:
        keep &= t <= end + 1e-12
    if not keep.any():
        raise ValueError(f"{series.spec.name}: no samples in [{start}, {end}] s")
    changes = {f.name: getattr(series, f.name)[keep] for f in dataclasses.fields(series)
               if isinstance(getattr(series, f.name), np.ndarray)}
    return dataclasses.replace(series, **changes)


def select(names: Sequence[str] | None) -> list[ScenarioSpec]:
    """The scenarios named (``caseNN_testK``), or all of them; ValueError for an unknown name."""
    specs = list_scenarios()
    if not names:
        return specs
    by_name = {s.name: s for s in specs}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise ValueError(f"unknown scenario(s) {', '.join(unknown)}; known: {', '.join(by_name)}")
    return [by_name[n] for n in names]


def index_entry(series: ScenarioSeries, rate_hz: float, counts: dict[str, int]) -> dict[str, Any]:
    """The index.yaml entry of one bag (plain YAML types)."""
    spec = series.spec
    return {
        "name": spec.name, "title": spec.title, "case": spec.case, "test": spec.test,
        "example": spec.example, "surface": spec.surface, "vv": float(spec.vv),
        "touch": list(spec.touch),
        "configurations": {"start": f"Conf_{spec.conf_start}", "end": f"Conf_{spec.conf_end}"},
        "duration": float(series.t[-1] - series.t[0]), "rate": float(rate_hz),
        "start_time": float(series.t[0]), "end_time": float(series.t[-1]),
        "messages": {bagio.INPUT_TOPICS[k][0]: int(counts[k]) for k in STEP_ORDER},
    }


def write_index(path: Path, entries: list[dict[str, Any]], rate_hz: float) -> None:
    import yaml

    doc = {
        "description": "Thesis scenarios (Abdo 2006, main_menu_dynamic.m) as rosbag2 MCAP input bags; "
                       "see rover_stability/bagio.py for topics, frames and QoS.",
        "epoch_ns": bagio.SCENARIO_EPOCH_NS,
        "epoch": "2023-11-14T22:13:20Z (header stamp of t = 0)",
        "rate": float(rate_hz),
        "topics": {topic: msgtype for topic, msgtype in (bagio.INPUT_TOPICS[k] for k in STEP_ORDER)},
        "frames": {"/imu/data": bagio.IMU_FRAME_ID, "/terrain": bagio.TERRAIN_FRAME_ID,
                   "/joint_states": bagio.JOINT_STATES_FRAME_ID},
        "bags": entries,
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True, width=100), encoding="utf-8")


def generate_bags(out: Path, *, rate_hz: float = DEFAULT_RATE_HZ, names: Sequence[str] | None = None,
                  start: float | None = None, end: float | None = None, replace: bool = False,
                  params: RoverParams | None = None, progress: Any = None) -> list[dict[str, Any]]:
    """Write the scenario bags and index.yaml into the new folder `out` (replace=True swaps an
    existing folder). Returns the index entries. progress: optional callable(str)."""
    if not rate_hz > 0:
        raise ValueError(f"rate must be positive, got {rate_hz}")
    specs = select(names)
    params = load_params() if params is None else params
    entries = []
    with bagio.StagedOutput(Path(out), replace=replace) as staged:
        staged.staging.mkdir()
        for spec in specs:
            series = slice_series(generate(spec, params, rate_hz), start, end)
            counts = bagio.write_scenario_bag(series, staged.staging / spec.name, rate_hz)
            entries.append(index_entry(series, rate_hz, counts))
            if progress is not None:
                progress(f"{spec.name}: {sum(counts.values())} messages")
        write_index(staged.staging / INDEX_NAME, entries, rate_hz)
        staged.commit()
    return entries
