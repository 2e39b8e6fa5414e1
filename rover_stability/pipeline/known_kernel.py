"""The known cycles' stages after the model as one compiled call (numba): `known_rows`, the
model's finish (output_kernel.finish_rows), the lifted wheels (output_kernel.lifted_rows), the
peer criteria (criteria_kernel.criteria_rows), the level policy (level_policy_kernel.decide_rows)
and the acceleration envelope (envelope_kernel.envelope_rows) of k cycles — the existing compiled
stages called in the order pipeline/known_cycles.py states, with no Python between them (the
node's one cycle crossed into compiled code six times; now twice: the model's kernel, then this).

Nothing here computes anything of its own: it calls those functions on the arrays they take,
copying the model's output columns into the C-contiguous (k, ...) arrays the later stages read
(the same values), so its results are theirs bit for bit (test_known_cycles compares every output
with the stages called one by one). Each cycle is computed on its own except by the policy (its
state carried from one cycle to the next, in place): k cycles in one call give the bits of the same
cycles one call at a time. The model itself is not called from here: it stays the kernel's own
entry points (serial, or parallel from kernel.PARALLEL_MIN_SAMPLES cycles), and linking its code
into this module would compile it a second time at setup (numba optimises a caller's module with
its callees' code).

The caller (known_cycles.run_known) runs the model (RoverModel.kernel_arguments, the kernel),
passes the policy's state with room for k more time-to-tip samples, runs the model again where
known_rows asks (KNOWN_RERUN) and falls back to the stages called one by one on KNOWN_REFUSED.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from rover_stability.criteria.criteria_kernel import criteria_rows
from rover_stability.model.attitude import HINT_NO_CONTACT
from rover_stability.model.envelope_kernel import envelope_rows
from rover_stability.model.kernel import _JIT
from rover_stability.model.output_kernel import finish_rows, lifted_rows
from rover_stability.pipeline.level_policy_kernel import decide_rows

#: known_rows' status: computed (no wheel lifted, or lifted_rows not asked for); computed, some
#: wheel lifted (all of them hinted off already); the model to run again on the cycles with a newly
#: lifted wheel (with the hints known_rows wrote); a cycle the model refuses (the caller's stages
#: then raise its error).
KNOWN_OK, KNOWN_LIFTED, KNOWN_RERUN, KNOWN_REFUSED = 0, 1, 2, 3
#: `columns`: the first output-table column (rover_model._OUT_FIELDS) of contact_points (12),
#: surface_normals (12), centre_of_mass, applied_force, applied_moment, attitude (3 each).
C_CONTACT, C_NORMALS, C_COM, C_FORCE, C_MOMENT, C_ATTITUDE = range(6)
#: Columns of output_kernel's derived and flag records that the later stages read.
_D_EDGE_MPW, _D_MARGIN_MIN, _D_MARGIN_MIN_PW = 12, 18, 19
_F_SUPPORT, _F_TIPPING, _F_MIN_EDGE, _F_SUPPORT_COUNT = 4, 8, 9, 11
#: `criterion` for the thesis margin (margin_min_per_weight); otherwise the row of criteria_rows' values.
THESIS_CRITERION = -1
_NO_CONTACT = np.uint8(HINT_NO_CONTACT)


@nb.njit(**_JIT)
def _columns(table: np.ndarray, first: int, out: np.ndarray) -> None:
    """out (n, ...) C-contiguous <- the table's columns first .. first + out[0].size."""
    flat = out.reshape((out.shape[0], out.size // out.shape[0]))
    for i in range(flat.shape[0]):
        for c in range(flat.shape[1]):
            flat[i, c] = table[i, first + c]


@nb.njit(**_JIT)
def known_rows(rows: np.ndarray, in_contact: np.ndarray, status: np.ndarray, index: np.ndarray, n_take: int,
               thesis: bool, weight: float, tipping_tolerance: float, table: np.ndarray, derived: np.ndarray,
               flags: np.ndarray, columns: np.ndarray, check_lifted: bool, ground_height: np.ndarray,
               tolerance: float, hint: np.ndarray, lifted: np.ndarray, values: np.ndarray, minima: np.ndarray,
               ew: np.ndarray, criterion: int, t_ns: np.ndarray, restart: np.ndarray, params: np.ndarray,
               ints: np.ndarray, reals: np.ndarray, window: np.ndarray, ints_out: np.ndarray, flags_out: np.ndarray,
               reals_out: np.ndarray, envelope: bool, linear_acceleration: np.ndarray, a_forward: np.ndarray,
               has_linear_acceleration: bool, scale: float, level: float, limit: float, null_tolerance: float,
               env_values: np.ndarray, env_edges: np.ndarray) -> int:
    """The known cycles' stages after the model for k cycles (module docstring); returns KNOWN_OK
    or KNOWN_LIFTED, or KNOWN_RERUN (the caller runs the model again on the cycles with a lifted
    wheel that was not hinted off, with `hint`, and calls again without check_lifted), or
    KNOWN_REFUSED.

    The model's output: rows (n_rows, k), in_contact (4, k), status (k,) (kernel.KernelOutput's).
    Finish (output_kernel.finish_rows): index, n_take, thesis, weight, tipping_tolerance; writes
    table, derived, flags (RoverModel._output_compiled's records). columns (6,) int64: C_* above.
    Lifted wheels (when check_lifted): ground_height (k, 4) m, tolerance (m); hint (k, 4) uint8,
    the input's hints, gets the lifted wheels NO_CONTACT; lifted (k, 4) bool is written.
    Criteria (criteria_kernel.criteria_rows on the wheels not hinted off): values (5, k, 4),
    minima (5, k), ew (k, 4, 2). Policy (level_policy_kernel.decide_rows): the driving values are
    margin_min_per_weight (criterion THESIS_CRITERION) or values[criterion]; t_ns, restart, params,
    the state ints, reals, window (room for k more samples), outputs ints_out, flags_out, reals_out.
    Envelope (when `envelope`; envelope_kernel.envelope_rows): the input's linear_acceleration
    (k, 3) when has_linear_acceleration, else a_forward (k,) the front wheels' acceleration;
    scale, level, limit, null_tolerance; env_values (k, 9), env_edges (k, 5)."""
    n = rows.shape[1]
    for i in range(n):
        if status[i] != 0:
            return KNOWN_REFUSED
    finish_rows(rows, in_contact, index, n_take, thesis, weight, tipping_tolerance, table, derived, flags)
    P = np.empty((n, 4, 3))
    _columns(table, columns[C_CONTACT], P)
    anything = check_lifted and lifted_rows(P, ground_height, tolerance, lifted)
    if anything:
        again = False
        for i in range(n):
            for w in range(4):
                if lifted[i, w]:
                    if hint[i, w] != _NO_CONTACT:
                        again = True
                    hint[i, w] = _NO_CONTACT
        if again:
            return KNOWN_RERUN
    nrm = np.empty((n, 4, 3))
    com, F, Mo, att = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    _columns(table, columns[C_NORMALS], nrm)
    _columns(table, columns[C_COM], com)
    _columns(table, columns[C_FORCE], F)
    _columns(table, columns[C_MOMENT], Mo)
    _columns(table, columns[C_ATTITUDE], att)
    support = np.empty((n, 4), np.bool_)
    for i in range(n):
        for w in range(4):
            support[i, w] = hint[i, w] != _NO_CONTACT
    criteria_rows(P, nrm, com, F, Mo, weight, support, values, minima, ew)
    edge, margin_min = np.empty(n, np.uint8), np.empty(n)
    tipping, count = np.empty(n, np.bool_), np.empty(n, np.uint8)
    for i in range(n):
        edge[i] = flags[i, _F_MIN_EDGE]
        margin_min[i] = derived[i, _D_MARGIN_MIN]
        tipping[i] = flags[i, _F_TIPPING] != 0
        count[i] = flags[i, _F_SUPPORT_COUNT]
    if criterion == THESIS_CRITERION:
        driving = np.empty((n, 1))
        for i in range(n):
            driving[i, 0] = derived[i, _D_MARGIN_MIN_PW]
    else:
        driving = values[criterion].copy()
    decide_rows(t_ns, driving, edge, margin_min, tipping, count, restart, params, ints, reals, window, ints_out,
                flags_out, reals_out)
    if envelope:
        edge_mpw = np.empty((n, 6))
        allowed = np.empty((n, 4), np.bool_)
        for i in range(n):
            for k in range(6):
                edge_mpw[i, k] = derived[i, _D_EDGE_MPW + k]
            for w in range(4):
                allowed[i, w] = flags[i, _F_SUPPORT + w] != 0
        envelope_rows(P, nrm, F, Mo, com, edge_mpw, allowed, att, linear_acceleration, a_forward,
                      has_linear_acceleration, weight, scale, level, limit, null_tolerance, env_values, env_edges)
    return KNOWN_LIFTED if anything else KNOWN_OK
