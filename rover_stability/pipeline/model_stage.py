"""The model stage of the pipeline (pure numpy, no ROS): k cycles' model inputs through one model
call with wheel contact from geometry, for the node (k = 1, RoverModel.step) and evaluate (the
whole recording, RoverModel.evaluate) alike."""
from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import fields, replace
from typing import Any

import numpy as np

from rover_stability.model import frames as fr
from rover_stability.model.attitude import HINT_NO_CONTACT
from rover_stability.model.rest_pose import contact_clearance, lifted_wheels
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel


@functools.cache
def _lifted_rows() -> Callable[[np.ndarray, np.ndarray, float, np.ndarray], bool]:
    """model/output_kernel.lifted_rows, imported at its first use (numba loads only then)."""
    from rover_stability.model.output_kernel import lifted_rows
    return lifted_rows


def evaluate_with_contact_from_geometry(model: RoverModel, inp: ModelInput, tolerance: float
                                        ) -> tuple[ModelInput, ModelOutput, list[tuple[str, ...]]]:
    """The model over k samples with wheel contact from geometry: at each cycle's attitude (the
    IMU's, or the kinematic rest pose) the clearance of each wheel's contact point above its
    ground, the platform height fitted to the lowest (rest_pose.contact_clearance of the model's
    own contact points); the wheels above `tolerance` (m) get the hint NO_CONTACT and those
    samples run again without them (the attitude, hence the geometry, does not depend on the
    hints). Returns the input the model ran on, its output and per sample the lifted wheels'
    labels (physical, "RF" ...). Raises what the model raises (InputError, AttitudeError,
    ContactError: ValueErrors)."""
    run = model.step if len(inp) == 1 else model.evaluate
    out = run(inp)
    # the clearance of each wheel's contact point above its ground, the platform height fitted to
    # the lowest (rest_pose.contact_clearance)
    names: list[tuple[str, ...]] = [()] * len(inp)
    if model.backend == "numba":               # compiled (output_kernel.lifted_rows, the same arithmetic)
        lifted = np.empty(inp.ground_height.shape, dtype=bool)
        # (C-contiguous: the one compiled signature; a batch's columns may be strided)
        if not _lifted_rows()(out.contact_points, np.ascontiguousarray(inp.ground_height), float(tolerance), lifted):
            return inp, out, names
    else:
        lifted = lifted_wheels(contact_clearance(out.contact_points[..., 2], inp.ground_height), tolerance)
        if not lifted.any():
            return inp, out, names
    # only the samples where a lifted wheel is not hinted NO_CONTACT yet run again (elsewhere the
    # hints, hence the output, stay as they are)
    rows = np.flatnonzero((lifted & (inp.contact_hint != HINT_NO_CONTACT)).any(axis=1))
    names = lifted_names(lifted)
    if rows.size == 0:
        return inp, out, names
    hint = inp.contact_hint.copy()
    hint[lifted] = HINT_NO_CONTACT
    inp = replace(inp, contact_hint=hint)
    if rows.size == len(inp):
        out = run(inp)
    else:
        sub_kw: dict[str, Any] = {f.name: (None if getattr(inp, f.name) is None else getattr(inp, f.name)[rows])
                                  for f in fields(inp)}
        again = model.evaluate(ModelInput(**sub_kw))
        for f in fields(out):
            if f.name in ("weight", "convention"):
                continue
            getattr(out, f.name)[rows] = getattr(again, f.name)
    return inp, out, names


def lifted_names(lifted: np.ndarray) -> list[tuple[str, ...]]:
    """Per sample the labels (physical, "RF" ...) of the lifted wheels (k, 4) bool."""
    names: list[tuple[str, ...]] = [()] * lifted.shape[0]
    for j in np.flatnonzero(lifted.any(axis=1)).tolist():
        names[j] = tuple(w.upper() for w, off in zip(fr.WHEELS, lifted[j]) if off)
    return names
