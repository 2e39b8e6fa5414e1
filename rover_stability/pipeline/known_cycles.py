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
"""
from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np

from rover_stability.criteria import peer_criteria as crit
from rover_stability.criteria.acceleration_envelope import EnvelopeRows, model_envelope_rows
from rover_stability.model.rover_model import ModelInput, ModelOutput, RoverModel
from rover_stability.pipeline.config import PipelineConfig
from rover_stability.pipeline.level_policy import PolicyResult, PolicyState, decide
from rover_stability.pipeline.model_stage import evaluate_with_contact_from_geometry

#: What the model stage raises on input it refuses (InputError, AttitudeError, ContactError are
#: ValueErrors; a degenerate solve an ArithmeticError or LinAlgError).
MODEL_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError)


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
    inp, out, lifted, peers = model_stage(model, inp, config)
    policy, state = decide(t_ns, out, peers, restart, state, config)
    envelopes = model_envelope_rows(model, inp, out, config.levels.alarm) if config.computes_envelope else None
    return KnownCycles(inp, out, lifted, peers, policy, envelopes), state
