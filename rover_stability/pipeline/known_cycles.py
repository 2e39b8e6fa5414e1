"""The known cycles' stages (no ROS): from k cycles' model inputs to their model outputs, peer
criteria, levels, times to tip and acceleration envelopes — one call sequence of the compiled
stages for the node (k = 1, a cycle of StabilityPipeline) and evaluate (k = the known cycles of
a recording, pipeline/batch.run_batch) alike.

:func:`run_known` runs, in order:

1. :func:`model_stage` — the model with wheel contact from geometry
   (model_stage.evaluate_with_contact_from_geometry: RoverModel.step for one cycle, RoverModel.evaluate
   for more, parallel from kernel.PARALLEL_MIN_SAMPLES; then output_kernel.lifted_rows, and the
   re-run with the lifted wheels hinted NO_CONTACT) and the peer criteria on the wheels not hinted
   off (criteria_kernel.criteria_rows). It raises what the model raises (MODEL_ERRORS), before
   anything else has run, so a caller's policy state is untouched then;
2. the level policy (level_policy.decide: level_policy_kernel.decide_rows and the time to tip),
   its state passed in and returned (advanced in place);
3. the acceleration envelope when the configuration computes it
   (acceleration_envelope.cycle_envelopes: envelope_kernel.envelope_rows' rows, all NaN where it
   cannot be computed).

Each stage treats every cycle on its own except the policy, which carries its state from one cycle
to the next: the stages of k cycles in one call give the bits of the same cycles one call at a
time (test_batch_evaluate, test_replay).

With the numba backend they are two compiled calls: the model's kernel (serial, or on numba's
threads from kernel.PARALLEL_MIN_SAMPLES cycles; its input as RoverModel.kernel_arguments makes
it), then pipeline/known_kernel.known_rows (the later stages' own compiled functions in this
order, no Python between them); the model runs again where a lifted wheel was not hinted off, and
Python wraps the outputs. Where they give up (a cycle the model refuses, input the kernel does not
take directly) the stages run one by one, as the numpy backend's do (test_known_cycles: the same
bits either way).
"""
from __future__ import annotations

import functools
import types
from dataclasses import fields, replace
from typing import Any, NamedTuple, Optional

import numpy as np

from rover_stability.criteria import peer_criteria as crit
from rover_stability.criteria.acceleration_envelope import (
    NULL_TOLERANCE,
    SEARCH_LIMIT,
    EnvelopeRows,
    _forward_acceleration,
    model_envelope_rows,
)
from rover_stability.model.attitude import HINT_NO_CONTACT
from rover_stability.model.dynamics import inertial_sign
from rover_stability.model.kernel_runtime import kernel_array
from rover_stability.model.margins import TIPPING_TOLERANCE
from rover_stability.model.rover_model import FINISH_INDEX, N_TAKE, OUTPUT_COLUMNS, ModelInput, ModelOutput, RoverModel
from rover_stability.pipeline.config import PipelineConfig
from rover_stability.pipeline.level_policy import (
    PolicyResult,
    PolicyState,
    decide,
    driving_row,
    params_of,
    room_for,
)
from rover_stability.pipeline.model_stage import evaluate_with_contact_from_geometry, lifted_names

#: What the model stage raises on input it refuses (InputError, AttitudeError, ContactError are
#: ValueErrors; a degenerate solve an ArithmeticError or LinAlgError).
MODEL_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError)
_I64, _BOOL = np.dtype(np.int64), np.dtype(np.bool_)
#: Stand-in for known_rows' a_forward where it is not read.
_NO_VALUES = np.zeros(1)


class ModelStage(NamedTuple):
    """The model stage of k cycles: the input the model ran on (the lifted wheels hinted
    NO_CONTACT), its output, per cycle the lifted wheels' labels (physical, "RF" ...) and the peer
    criteria."""

    model_input: ModelInput
    output: ModelOutput
    lifted: list[tuple[str, ...]]
    criteria: crit.CriteriaOutput


class KnownCycles(NamedTuple):
    """The stages of k known cycles (:func:`run_known`): the model stage's fields, the policy's
    result (levels, times to tip, reasons) and the acceleration envelopes' rows (None when the
    configuration computes none)."""

    model_input: ModelInput
    output: ModelOutput
    lifted: list[tuple[str, ...]]
    criteria: crit.CriteriaOutput
    policy: PolicyResult
    envelopes: Optional[EnvelopeRows]


def model_stage(model: RoverModel, inp: ModelInput, config: PipelineConfig) -> ModelStage:
    """The model with contact from geometry and the peer criteria of k cycles (module docstring,
    1.); raises MODEL_ERRORS."""
    with np.errstate(all="ignore"):
        inp, out, lifted = evaluate_with_contact_from_geometry(model, inp, config.contact_height_tolerance)
        peers = crit.model_criteria(out, crit.support_from_hint(inp.contact_hint))
    return ModelStage(inp, out, lifted, peers)


def run_known(model: RoverModel, config: PipelineConfig, inp: ModelInput, t_ns: np.ndarray, restart: np.ndarray,
              state: PolicyState) -> tuple[KnownCycles, PolicyState]:
    """The stages of k known cycles in order (module docstring): inp their model inputs, t_ns (k,)
    int64 their joint-state stamps, restart (k,) bool the policy restarts before that cycle (it
    follows an UNKNOWN one), state the policy's state before the first (advanced in place and
    returned). Raises MODEL_ERRORS from the model stage, before the policy runs."""
    compiled = _compiled_known(model, config, inp, t_ns, restart, state)
    if compiled is not None:
        return compiled, state
    inp, out, lifted, peers = model_stage(model, inp, config)
    policy, state = decide(t_ns, out, peers, restart, state, config)
    envelopes = model_envelope_rows(model, inp, out, config.levels.alarm) if config.computes_envelope else None
    return KnownCycles(inp, out, lifted, peers, policy, envelopes), state


@functools.cache
def _kernel() -> Any:
    """pipeline/known_kernel.py and the model kernel's module, imported at the first use (numba
    loads only then)."""
    from rover_stability.model import kernel, output_kernel
    from rover_stability.pipeline import known_kernel

    return types.SimpleNamespace(known=known_kernel, model=kernel, output=output_kernel)


#: The last (model, configuration) pairs' known_rows constants (by identity; a few live at a time).
_Constants = tuple[float, float, float, int, np.ndarray, float]
_CONSTANTS: dict[tuple[int, int], tuple[RoverModel, PipelineConfig, _Constants]] = {}


def _constants(model: RoverModel, config: PipelineConfig) -> _Constants:
    """known_rows' constants of a model and a configuration (frozen; cached by identity): the
    weight (N), the tipping tolerance (N, N*m), the contact height tolerance (m), the driving
    criterion's row, the policy's parameters and the envelope's scale (inertial sign x mass, kg)."""
    key = (id(model), id(config))
    hit = _CONSTANTS.get(key)
    if hit is not None and hit[0] is model and hit[1] is config:
        return hit[2]
    weight = float(model.params.weight)
    constants = (weight, TIPPING_TOLERANCE * weight, float(config.contact_height_tolerance), driving_row(config),
                 params_of(config, model.convention != "thesis", weight),
                 float(inertial_sign(model.convention) * model.params.total_mass))
    if len(_CONSTANTS) > 8:
        _CONSTANTS.clear()
    _CONSTANTS[key] = (model, config, constants)
    return constants


def _model_rows(model: RoverModel, inp: ModelInput) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """The model kernel's output (rows, in_contact, case, status: kernel.KernelOutput's arrays) of
    k cycles as RoverModel would compute them (serial, parallel from kernel.PARALLEL_MIN_SAMPLES),
    or None where RoverModel would not run the kernel directly (RoverModel.kernel_arguments)."""
    arguments = model.kernel_arguments(inp)
    return None if arguments is None else _kernel_rows(*arguments, len(inp))


def _kernel_rows(kernel_input: Any, par: Any, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The model kernel on its arguments (RoverModel.kernel_arguments) of k cycles: serial, or on
    numba's threads from kernel.PARALLEL_MIN_SAMPLES (RoverModel.evaluate's rule)."""
    fastpath = _kernel().model
    if k >= fastpath.PARALLEL_MIN_SAMPLES:
        return tuple(fastpath.evaluate_rows_parallel(kernel_input, par))
    return fastpath._rows_serial(*kernel_input, *par)


def _compiled_known(model: RoverModel, config: PipelineConfig, inp: ModelInput, t_ns: np.ndarray,
                    restart: np.ndarray, state: PolicyState) -> KnownCycles | None:
    """run_known by the model's kernel and one compiled call of the later stages
    (known_kernel.known_rows) with the numba backend; the model runs again on the cycles with a
    lifted wheel that was not hinted off (their hints NO_CONTACT, as evaluate_with_contact_from_geometry
    does). None where the model's kernel would not take the input directly
    (RoverModel.kernel_arguments) or a cycle is refused: the stages then run one by one (and raise
    what they raise). known_rows gives up before the policy runs, so the policy's state is
    advanced only by a call that succeeds."""
    level = config.levels.alarm
    envelope = config.computes_envelope
    if model.backend != "numba" or (envelope and not level >= 0.0):
        return None
    arguments = model.kernel_arguments(inp)
    if arguments is None:
        return None
    kernel_input = arguments[0]
    rows, in_contact, case, status = _kernel_rows(*arguments, len(inp))
    kk = _kernel()
    k = len(inp)
    t_ns = kernel_array(t_ns, _I64)
    restart = kernel_array(restart, _BOOL)
    if t_ns.shape != (k,) or restart.shape != (k,):
        raise ValueError(f"known cycles: {k} inputs but {t_ns.shape[0]} stamps and {restart.shape[0]} restarts")
    table, derived = np.empty((k, N_TAKE)), np.empty((k, kk.output.N_DERIVED))
    flags = np.empty((k, kk.output.N_FLAGS), np.uint8)
    hint = np.array(inp.contact_hint, dtype=np.uint8, order="C")
    lifted = np.empty((k, 4), np.bool_)
    values, minima, ew = np.empty((5, k, 4)), np.empty((5, k)), np.empty((k, 4, 2), np.int64)
    ints_out, flags_out, reals_out = np.empty((2, k), np.int64), np.empty((2, k), np.bool_), np.empty((2, k))
    env_values, env_edges = np.empty((k, 9)), np.empty((k, 5), np.int64)
    weight, tipping, tolerance, row, params, scale = _constants(model, config)
    # the model's own input arrays (C-contiguous, writable: RoverModel.kernel_arguments)
    la, has_la = kernel_input.linear_acceleration, kernel_input.has_linear_acceleration
    ground = kernel_input.ground_height
    a_forward = (_NO_VALUES if has_la or not envelope else np.ascontiguousarray(_forward_acceleration(model, inp)))
    room_for(state, k)

    def later_stages(check_lifted: bool) -> int:
        return int(kk.known.known_rows(
            rows, in_contact, status, FINISH_INDEX, N_TAKE, model.convention == "thesis", weight, tipping, table,
            derived, flags, OUTPUT_COLUMNS, check_lifted, ground, tolerance, hint, lifted, values, minima, ew, row,
            t_ns, restart, params, state.ints, state.reals, state.window, ints_out, flags_out, reals_out, envelope,
            la, a_forward, has_la, scale, float(level), SEARCH_LIMIT, NULL_TOLERANCE, env_values, env_edges))

    done = later_stages(True)
    anything = done != kk.known.KNOWN_OK
    if done == kk.known.KNOWN_RERUN:
        # the cycles whose lifted wheels were not hinted off run again with them off
        again = np.flatnonzero((lifted & (inp.contact_hint != HINT_NO_CONTACT)).any(axis=1))
        hinted = replace(inp, contact_hint=hint)
        rerun = _model_rows(model, hinted if again.size == k else _samples(hinted, again))
        if rerun is None:
            return None
        if again.size == k:
            rows, in_contact, case, status = rerun
        else:
            rows[:, again], in_contact[:, again], case[again], status[again] = rerun
        done = later_stages(False)
    if done == kk.known.KNOWN_REFUSED:
        return None
    out = model.output_of_records(table, derived, flags, case)
    if anything:
        inp = replace(inp, contact_hint=hint)
    names: list[tuple[str, ...]] = lifted_names(lifted) if anything else [()] * k
    peers = crit.criteria_output(values, minima, ew, crit.support_from_hint(hint))
    return KnownCycles(inp, out, names, peers, PolicyResult(ints_out, flags_out, reals_out, out, config),
                       EnvelopeRows(env_values, env_edges, level) if envelope else None)


def _samples(inp: ModelInput, rows: np.ndarray) -> ModelInput:
    """The samples `rows` (indices) of an input."""
    kw: dict[str, Any] = {f.name: (None if getattr(inp, f.name) is None else getattr(inp, f.name)[rows])
                          for f in fields(inp)}
    return ModelInput(**kw)


def warm() -> None:
    """Compile (or load) known_kernel.known_rows for the one signature run_known passes
    (model/kernel_cache): one cycle of Conf_0 at rest through the default configuration."""
    from rover_stability.model.kernel_cache import warm_input
    from rover_stability.model.rover_parameters import load_params

    config = PipelineConfig()
    model = RoverModel(load_params(), config.convention, backend=config.model_backend)
    if model.backend == "numba":
        run_known(model, config, warm_input(1), np.zeros(1, np.int64), np.zeros(1, np.bool_), PolicyState())
