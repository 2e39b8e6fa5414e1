"""The model's outputs from the kernel's output table, compiled (numba): `RoverModel._finish`'s rules
for n samples in one call, for `step` (n = 1, a cycle of the node) and `evaluate` (n samples) alike.

`finish_rows` reads the kernel's table (rows (n_rows, n), kernel.KernelOutput; layout
rover_model._output_layout) and writes three flat arrays whose rows are the three records of
rover_model (`_ROW_RECORD`: the table's columns in REP 103 axes, physical wheel order and
frames.JOINTS; `_DERIVED_RECORD`: the margins by convention, their minimum; `_FLAG_RECORD`: the
flags and codes, one byte each). The rules, per sample (rover_model._finish states them on whole
arrays and is this function's test oracle: the numpy backend; the same values bit for bit):

* support: the table's allowed flags > 0.5; tipping: any |balance residual| > tipping_tolerance
  (margins.TIPPING_TOLERANCE x weight: margins.is_tipping);
* `thesis`: the margins and critical moments of the table; the minimum over the four sides, its
  edge the first within 1e-12 x weight of it, its support pair the side's;
* `physical`: the margins are the rectangle sides' edge margins (NaN where not an edge), the
  critical moments NaN where the side is not an edge; the minimum over the support polygon's
  edges (0 without one, its pair support.NO_EDGE), at most 0 while tipping; its side (or NO_EDGE
  for a diagonal);
* per weight: each margin divided by the weight.

`index` packs the integer layouts (an argument, not a global: numba's cache would keep a changed
global of another module): the n_take table rows of the output columns, then the rows of the
edge margins (6), the allowed flags (4), the residual (3), the margins (4) and critical moments
(4), then support.RECTANGLE_PAIRS (4) and frames.THESIS_TO_PHYSICAL (4).
"""
from __future__ import annotations

import numba as nb
import numpy as np

from rover_stability.model.kernel import _JIT_NO_NRT, _fmin

#: Integers of `index` after its n_take table rows: edges, support, residual, margin, critical
#: rows (21), rectangle pairs (4), thesis leg of each physical wheel (4).
N_INDEX_TAIL = 6 + 4 + 3 + 4 + 4 + 4 + 4
#: Columns of the derived record (margin, critical_moments, margin_per_weight 4 each,
#: edge_margin_per_weight 6, margin_min, margin_min_per_weight) and of the flag record
#: (in_contact 4, support 4, tipping, min_edge, edge_count, support_count, margin_min_edge).
N_DERIVED = 20
N_FLAGS = 13
#: support.NO_EDGE (a diagonal or no edge).
_NO_EDGE = 255


@nb.njit(**_JIT_NO_NRT)
def finish_rows(rows: np.ndarray, in_contact: np.ndarray, index: np.ndarray, n_take: int, thesis: bool,
                weight: float, tipping_tolerance: float, table: np.ndarray, derived: np.ndarray,
                flags: np.ndarray) -> None:
    """The outputs of n samples (module docstring).

    In: rows (n_rows, n) the kernel's table; in_contact (4, n) bool in thesis leg order; index
    (n_take + N_INDEX_TAIL,) int64 the layouts; thesis the convention; weight (N);
    tipping_tolerance (N, N*m).
    Out: table (n, n_take) float64 the output columns; derived (n, N_DERIVED) float64; flags
    (n, N_FLAGS) uint8 (0 / 1 for the bool flags)."""
    n = rows.shape[1]
    e0 = n_take
    s0, r0, m0, c0 = e0 + 6, e0 + 10, e0 + 13, e0 + 17
    p0, w0 = e0 + 21, e0 + 25
    tie = 1e-12 * weight
    for i in range(n):
        for c in range(n_take):
            table[i, c] = rows[index[c], i]
        count = 0
        for w in range(4):
            on = rows[index[s0 + w], i] > 0.5
            flags[i, 4 + w] = on
            count += on
            flags[i, w] = in_contact[index[w0 + w], i]
        tipping = False
        for k in range(3):
            if abs(rows[index[r0 + k], i]) > tipping_tolerance:
                tipping = True
        edge_count = 0
        for k in range(6):
            e = rows[index[e0 + k], i]
            derived[i, 12 + k] = e / weight
            if e == e:
                edge_count += 1
        if thesis:
            mmin = rows[index[m0], i]
            for k in range(1, 4):
                mmin = _fmin(mmin, rows[index[m0 + k], i])        # numpy's: a NaN side stays NaN
            min_edge = 0
            for k in range(4):
                if rows[index[m0 + k], i] <= mmin + tie:
                    min_edge = k
                    break
            min_pair = index[p0 + min_edge]
            for k in range(4):
                m = rows[index[m0 + k], i]
                derived[i, k] = m
                derived[i, 4 + k] = rows[index[c0 + k], i]
                derived[i, 8 + k] = m / weight
        else:
            mmin = np.inf
            for k in range(6):
                e = rows[index[e0 + k], i]
                if e == e and e < mmin:
                    mmin = e
            if edge_count == 0:
                mmin = 0.0
                min_pair = _NO_EDGE
            else:
                min_pair = 0
                for k in range(6):
                    e = rows[index[e0 + k], i]
                    if e == e and e <= mmin + tie:
                        min_pair = k
                        break
            if tipping and mmin > 0.0:
                mmin = 0.0
            min_edge = _NO_EDGE
            for k in range(4):
                pair = index[p0 + k]
                if pair == min_pair:
                    min_edge = k
                m = rows[index[e0 + pair], i]
                derived[i, k] = m
                derived[i, 4 + k] = rows[index[c0 + k], i] if m == m else np.nan
                derived[i, 8 + k] = m / weight
        derived[i, 18] = mmin
        derived[i, 19] = mmin / weight
        flags[i, 8] = tipping
        flags[i, 9] = min_edge
        flags[i, 10] = edge_count
        flags[i, 11] = count
        flags[i, 12] = min_pair


@nb.njit(**_JIT_NO_NRT)
def lifted_rows(contact_points: np.ndarray, ground_height: np.ndarray, tolerance: float, lifted: np.ndarray) -> bool:
    """rest_pose.lifted_wheels(rest_pose.contact_clearance(contact_points[..., 2], ground_height),
    tolerance) for n samples (the same arithmetic, bit for bit): contact_points (n, 4, 3) m
    (ModelOutput's), ground_height (n, 4) m; writes lifted (n, 4) bool, the wheels whose contact
    point is more than `tolerance` (m) above its ground with the platform height fitted to the
    lowest. Returns whether any wheel is lifted."""
    n = contact_points.shape[0]
    anything = False
    for i in range(n):
        low = np.inf
        for w in range(4):
            low = _fmin(low, contact_points[i, w, 2] - ground_height[i, w])   # a NaN wheel: all NaN
        for w in range(4):
            off = (contact_points[i, w, 2] - ground_height[i, w]) - low > tolerance
            lifted[i, w] = off
            anything = anything or off
    return anything
