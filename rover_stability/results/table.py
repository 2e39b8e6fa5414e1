"""The results table: one row per stability cycle (the evaluate CSV and the report's input).

Columns (docs/CONTRACT.md, exactly and in this order; later issues may append, never reorder)::

    t, roll, pitch, yaw, fn_rf, fn_rr, fn_lf, fn_lr, contact_rf, contact_rr, contact_lf,
    contact_lr, mu_x, mu_y, mu_z, crit_front, crit_rear, crit_left, crit_right,
    margin_front, margin_rear, margin_left, margin_right, margin_min, level

then, when present, the optional columns in this order: fasm_min, ssm_min, nesm_min, dsm_min,
time_to_tip, support, margin_min_edge, tipping, ax_min, ax_max, ay_min, ay_max,
dmargin_d_differential_r, dmargin_d_differential_l, dmargin_d_conjunctional_r,
dmargin_d_conjunctional_l, dmargin_d_shoulder_rf, dmargin_d_shoulder_rr, dmargin_d_shoulder_lf,
dmargin_d_shoulder_lr.
t: s from the first stamp; angles rad (REP 103 roll/pitch/yaw); forces N;
moments N*m (REP 103 axes, gravity-aligned platform frame); contact 0/1; level by name in the
CSV (OK/WARN/ALARM/UNKNOWN) and as stability.* uint8 codes in memory. UNKNOWN rows: numeric
cells empty in the CSV, NaN in memory. fasm_min N, ssm_min, nesm_min, dsm_min m (the peer
criteria's minima over the edges, criteria.py); time_to_tip s: on a known row an empty cell means
no crossing is predicted (+inf in memory; written empty, read back as +inf), and NaN (unknown) is
written ``nan``; on an UNKNOWN row the cell is empty like every numeric cell (NaN in memory).
The support columns (model/support.py; every source that has them: the model, the cycles, bags
whose StabilityMargin carries them): support, the wheels that may carry load joined by "+"
(e.g. ``rf+rr+lf``; empty when none or UNKNOWN), margin_min_edge, the support polygon's edge of
margin_min (e.g. ``rr-lf``; empty when none or UNKNOWN), tipping 1/0 (no non-negative
normal-force distribution balances the load; empty when UNKNOWN). In the physical convention
margin_front ... margin_right (and crit_*) are empty where that side is not an edge of the
support polygon.
ax_min, ax_max, ay_min, ay_max m/s^2: the acceleration envelope (criteria/acceleration_envelope.py;
``inf``/``-inf`` when unbounded, empty when UNKNOWN or no admissible range).
dmargin_d_<joint> m/rad: the margin's sensitivity (advisor/sensitivity.py; evaluate --sensitivity;
empty when UNKNOWN or without a derivative).

Sources of a :class:`ResultTable`:

* :func:`table_from_model` — a batch :class:`~rover_stability.model.rover_model.ModelOutput` and its levels;
* :func:`table_from_cycles` — pipeline CycleResult-like objects (duck-typed: ``stamp``,
  ``level``, ``output``);
* :func:`read_csv` — a CSV written by :func:`write_csv` (floats in repr precision: exact);
* :func:`table_from_output_bag` — an MCAP rosbag2 bag with the /stability/* output topics;
* :func:`load_results` — any of: an evaluate output DIR, a CSV file, a bag dir or .mcap file.

Malformed input raises :class:`ResultsError` (a ValueError) naming the file.
"""
from __future__ import annotations

import csv
import math
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from rover_stability.model.frames import EDGES, RECONFIGURABLE_JOINTS, WHEELS
from rover_stability.model.margins import LEVEL_NAMES, UNKNOWN
from rover_stability.pipeline.stamps import stamp_ns
from rover_stability.results.messages import OUTPUT_TOPICS

__all__ = [
    "ATTITUDE_COLUMNS", "COLUMNS", "CONTACT_COLUMNS", "CRITICAL_COLUMNS", "CSV_NAME",
    "FORCE_COLUMNS", "MARGIN_COLUMNS", "CRITERIA_COLUMNS", "SUPPORT_COLUMNS", "TEXT_COLUMNS",
    "MOMENT_COLUMNS", "MOMENT_PARTS", "OPTIONAL_COLUMNS", "SENSITIVITY_COLUMNS",
    "OUTPUT_BAG_NAME", "ResultTable", "ResultsError", "TOPICS", "load_results", "read_csv",
    "float_cells", "table_from_cycles", "table_from_known", "table_from_model", "table_from_output_bag",
    "write_csv", "write_csv_reference",
]

ATTITUDE_COLUMNS: tuple[str, ...] = ("roll", "pitch", "yaw")
FORCE_COLUMNS: tuple[str, ...] = tuple(f"fn_{w}" for w in WHEELS)
CONTACT_COLUMNS: tuple[str, ...] = tuple(f"contact_{w}" for w in WHEELS)
MOMENT_COLUMNS: tuple[str, ...] = ("mu_x", "mu_y", "mu_z")
CRITICAL_COLUMNS: tuple[str, ...] = tuple(f"crit_{e}" for e in EDGES)
MARGIN_COLUMNS: tuple[str, ...] = tuple(f"margin_{e}" for e in EDGES)

#: The contract's columns, in order.
COLUMNS: tuple[str, ...] = (
    ("t",) + ATTITUDE_COLUMNS + FORCE_COLUMNS + CONTACT_COLUMNS + MOMENT_COLUMNS
    + CRITICAL_COLUMNS + MARGIN_COLUMNS + ("margin_min", "level")
)
#: Columns appended by the peer-criteria work, in order.
CRITERIA_COLUMNS: tuple[str, ...] = ("fasm_min", "ssm_min", "nesm_min", "dsm_min", "time_to_tip")
#: Columns appended by the support-polygon work (issue 11), in order.
SUPPORT_COLUMNS: tuple[str, ...] = ("support", "margin_min_edge", "tipping")
#: Of those, the text columns (str arrays in memory, "" when none or UNKNOWN).
TEXT_COLUMNS: tuple[str, ...] = ("support", "margin_min_edge")
#: Optional columns, in order (any subset may be present).
#: Columns appended by the supervisor issue (14): the acceleration envelope (m/s^2; +-inf
#: unbounded, NaN when UNKNOWN), /stability/acceleration_limits.
ENVELOPE_COLUMNS: tuple[str, ...] = ("ax_min", "ax_max", "ay_min", "ay_max")
#: Columns appended by the configuration-advisor issue (21): d margin_min_per_weight / d joint of
#: the eight reconfigurable joints (m/rad; advisor/sensitivity.py; NaN when UNKNOWN or no derivative).
SENSITIVITY_COLUMNS: tuple[str, ...] = tuple(f"dmargin_d_{j}" for j in RECONFIGURABLE_JOINTS)
OPTIONAL_COLUMNS: tuple[str, ...] = CRITERIA_COLUMNS + SUPPORT_COLUMNS + ENVELOPE_COLUMNS + SENSITIVITY_COLUMNS
#: What each column holds, with its unit: the single source of docs/reference.md's CSV table
#: (tools/reference_docs.py; test/test_docs.py checks that every column has one).
COLUMN_DOCS: dict[str, str] = {
    "t": "s from the bag's first stamp (the joint-state header stamp)",
    **{c: f"platform {c} (rad, REP 103: x forward, y left, z up)" for c in ATTITUDE_COLUMNS},
    **{f"fn_{w}": f"normal force of wheel {w.upper()} (N)" for w in WHEELS},
    **{f"contact_{w}": f"1 when wheel {w.upper()} carries load, else 0" for w in WHEELS},
    **{f"mu_{a}": f"universal moment about {a} (N*m, the output frame)" for a in "xyz"},
    **{f"crit_{e}": f"critical moment of the {e} side (N*m; physical convention: empty when that side is "
                    "not an edge of the support)" for e in EDGES},
    **{f"margin_{e}": f"margin of the {e} side (N*m; physical convention: empty when that side is not an edge "
                      "of the support)" for e in EDGES},
    "margin_min": "minimum margin over the support polygon's edges (N*m)",
    "level": "OK, WARN, ALARM or UNKNOWN (numeric cells of an UNKNOWN row are empty)",
    "fasm_min": "minimum Force-Angle measure over the edges (N)",
    "ssm_min": "minimum static stability margin (m)",
    "nesm_min": "minimum normalised energy stability margin (m)",
    "dsm_min": "minimum dynamic stability margin (m)",
    "time_to_tip": "predicted time until the driving value reaches zero (s; empty on a known row: no crossing "
                   "predicted)",
    "support": "the wheels that may carry load joined by + (e.g. rf+rr+lf; empty for none)",
    "margin_min_edge": "the edge of margin_min named by its wheels (e.g. rr-lf; empty when none)",
    "tipping": "1 when no non-negative normal-force distribution balances the load, else 0",
    "ax_min": "acceleration envelope: lowest admissible forward acceleration (m/s^2; -inf unbounded)",
    "ax_max": "acceleration envelope: highest admissible forward acceleration (m/s^2; inf unbounded)",
    "ay_min": "acceleration envelope: lowest admissible leftward acceleration (m/s^2; -inf unbounded)",
    "ay_max": "acceleration envelope: highest admissible leftward acceleration (m/s^2; inf unbounded)",
    **{c: f"d margin_min_per_weight / d {c[len('dmargin_d_'):]} of the active edge (m/rad; evaluate --sensitivity; "
          "empty when UNKNOWN or no derivative)" for c in SENSITIVITY_COLUMNS},
}
#: Numeric columns that are NaN on UNKNOWN rows (everything but t and level).
VALUE_COLUMNS: tuple[str, ...] = tuple(c for c in COLUMNS if c not in ("t", "level"))

#: Parts of the universal moment (UniversalMoment.msg / ModelOutput), each (N, 3) N*m, REP 103.
#: Not CSV columns: kept in ResultTable.decomposition when the source provides them.
MOMENT_PARTS: tuple[str, ...] = ("moment_gravity", "moment_inertial", "moment_normal",
                                 "moment_joint_torque")

#: Output topics (docs/CONTRACT.md) read by table_from_output_bag.
TOPICS: dict[str, str] = {key: OUTPUT_TOPICS[key][0]
                          for key in ("margin", "normal_forces", "universal_moment", "critical_moments",
                                      "acceleration_limits")}
#: Peer-criteria messages (/stability/criteria) are found by type, on any topic.
CRITERIA_TYPE = OUTPUT_TOPICS["criteria"][1]
#: Names inside an evaluate output DIR.
CSV_NAME = "outputs.csv"
OUTPUT_BAG_NAME = "outputs"

_NAME_TO_LEVEL: dict[str, int] = {name: code for code, name in LEVEL_NAMES.items()}


class ResultsError(ValueError):
    """Malformed or missing results input; the message names the file."""


# --- the table ---------------------------------------------------------------------------------
@dataclass(eq=False)
class ResultTable:
    """Columns of the results table (numpy arrays, all of length N).

    The contract's columns are float64 arrays except ``level`` (uint8 stability codes);
    contact columns hold 0.0/1.0 (NaN on UNKNOWN rows). Optional columns are None when absent.
    Not columns (never in the CSV): ``name`` (a label for reports), ``source`` (the file read),
    ``t0`` (absolute stamp of t = 0 in s, NaN if unknown), ``decomposition`` (MOMENT_PARTS ->
    (N, 3) arrays, or None), ``meta`` (e.g. the margin messages' convention and criterion) and
    ``notes`` (remarks of the reader, e.g. rows with a missing topic).
    """

    t: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    fn_rf: np.ndarray
    fn_rr: np.ndarray
    fn_lf: np.ndarray
    fn_lr: np.ndarray
    contact_rf: np.ndarray
    contact_rr: np.ndarray
    contact_lf: np.ndarray
    contact_lr: np.ndarray
    mu_x: np.ndarray
    mu_y: np.ndarray
    mu_z: np.ndarray
    crit_front: np.ndarray
    crit_rear: np.ndarray
    crit_left: np.ndarray
    crit_right: np.ndarray
    margin_front: np.ndarray
    margin_rear: np.ndarray
    margin_left: np.ndarray
    margin_right: np.ndarray
    margin_min: np.ndarray
    level: np.ndarray
    fasm_min: Optional[np.ndarray] = None
    ssm_min: Optional[np.ndarray] = None
    nesm_min: Optional[np.ndarray] = None
    dsm_min: Optional[np.ndarray] = None
    time_to_tip: Optional[np.ndarray] = None
    support: Optional[np.ndarray] = None
    margin_min_edge: Optional[np.ndarray] = None
    tipping: Optional[np.ndarray] = None
    ax_min: Optional[np.ndarray] = None
    ax_max: Optional[np.ndarray] = None
    ay_min: Optional[np.ndarray] = None
    ay_max: Optional[np.ndarray] = None
    dmargin_d_differential_r: Optional[np.ndarray] = None
    dmargin_d_differential_l: Optional[np.ndarray] = None
    dmargin_d_conjunctional_r: Optional[np.ndarray] = None
    dmargin_d_conjunctional_l: Optional[np.ndarray] = None
    dmargin_d_shoulder_rf: Optional[np.ndarray] = None
    dmargin_d_shoulder_rr: Optional[np.ndarray] = None
    dmargin_d_shoulder_lf: Optional[np.ndarray] = None
    dmargin_d_shoulder_lr: Optional[np.ndarray] = None
    name: str = ""
    source: Optional[Path] = None
    t0: float = math.nan
    decomposition: Optional[dict[str, np.ndarray]] = None
    meta: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        n = None
        for name in COLUMNS + OPTIONAL_COLUMNS:
            value = getattr(self, name)
            if value is None:
                if name in COLUMNS:
                    raise ValueError(f"column {name!r} is missing")
                continue
            if name in TEXT_COLUMNS:
                if isinstance(value, np.ndarray) and value.dtype == object and value.ndim == 1 \
                        and set(map(type, value.tolist())) <= {str}:
                    arr = value.copy()                       # already text (the batch's): no str() per cell
                else:
                    arr = np.array([str(v) for v in value], dtype=object)
            else:
                arr = np.asarray(value, dtype=np.uint8 if name == "level" else np.float64)
            if arr.ndim != 1:
                raise ValueError(f"column {name!r} must be 1-D, got shape {arr.shape}")
            if n is None:
                n = arr.shape[0]
            elif arr.shape[0] != n:
                raise ValueError(f"column {name!r} has {arr.shape[0]} rows, 't' has {n}")
            setattr(self, name, arr)
        if np.any(self.level > UNKNOWN):
            raise ValueError(f"level codes must be {sorted(LEVEL_NAMES)}, got {sorted(set(self.level.tolist()))}")
        if self.decomposition is not None:
            for part, arr in self.decomposition.items():
                if part not in MOMENT_PARTS or np.shape(arr) != (n, 3):
                    raise ValueError(f"decomposition {part!r}: expected one of {MOMENT_PARTS} "
                                     f"with shape ({n}, 3), got {np.shape(arr)}")

    @classmethod
    def from_columns(cls, columns: Mapping[str, Any], **meta: Any) -> ResultTable:
        """A table from a mapping column name -> values (every contract column, optional ones
        as present); ``meta`` sets the non-column attributes (name, source, t0, ...)."""
        unknown = set(columns) - set(COLUMNS) - set(OPTIONAL_COLUMNS)
        if unknown:
            raise ValueError(f"unknown columns {sorted(unknown)}")
        missing = [c for c in COLUMNS if c not in columns]
        if missing:
            raise ValueError(f"missing columns {missing}")
        return cls(**dict(columns), **meta)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def columns(self) -> list[str]:
        """The column names present, in CSV order."""
        return list(COLUMNS) + [c for c in OPTIONAL_COLUMNS if getattr(self, c) is not None]

    def column(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise KeyError(f"no column {name!r}; the columns are {self.columns}")
        return getattr(self, name)

    def to_columns(self) -> dict[str, np.ndarray]:
        """Column name -> array, in CSV order."""
        return {c: getattr(self, c) for c in self.columns}

    @property
    def known(self) -> np.ndarray:
        """(N,) True where the level is not UNKNOWN."""
        return self.level != UNKNOWN

    def stack(self, names: Sequence[str]) -> np.ndarray:
        """Columns side by side (N, len(names)), e.g. ``stack(FORCE_COLUMNS)``."""
        return np.column_stack([self.column(c) for c in names])

    @property
    def has_attitude(self) -> bool:
        return bool(np.any(np.isfinite(self.stack(ATTITUDE_COLUMNS))))

    def equals(self, other: ResultTable) -> bool:
        """Exact equality of the columns present (NaN equals NaN; the sign of zero counts)."""
        if self.columns != other.columns or len(self) != len(other):
            return False
        for c in self.columns:
            a, b = getattr(self, c), getattr(other, c)
            if c == "level" or c in TEXT_COLUMNS:
                if not np.array_equal(a, b):
                    return False
            elif not (np.array_equal(a, b, equal_nan=True)
                      and np.array_equal(np.signbit(a), np.signbit(b))):
                return False
        return True


def _nan_columns(n: int, names: Iterable[str]) -> dict[str, np.ndarray]:
    return {c: np.full(n, np.nan) for c in names}


def _blank_unknown(cols: dict[str, np.ndarray], level: np.ndarray) -> None:
    """NaN in every numeric cell (but t) of the UNKNOWN rows."""
    unknown = level == UNKNOWN
    if np.any(unknown):
        for c, arr in cols.items():
            if c not in ("t", "level"):
                arr[unknown] = "" if c in TEXT_COLUMNS else np.nan


def _check_optional(extra: Optional[Mapping[str, Any]], n: int) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for name, values in (extra or {}).items():
        if name not in OPTIONAL_COLUMNS:
            raise ValueError(f"unknown optional column {name!r}; they are {OPTIONAL_COLUMNS}")
        arr = np.array(values, dtype=object if name in TEXT_COLUMNS else float)
        if arr.shape != (n,):
            raise ValueError(f"optional column {name!r}: expected shape ({n},), got {arr.shape}")
        out[name] = arr
    return out


# --- from the model ----------------------------------------------------------------------------
def _columns_from_output(out: Any) -> dict[str, np.ndarray]:
    """Value columns (not t, level) from a ModelOutput-like batch (copies)."""
    cols: dict[str, np.ndarray] = {}
    att = np.asarray(out.attitude, float)
    fn = np.asarray(out.normal_force, float)
    contact = np.asarray(out.in_contact).astype(float)
    mu = np.asarray(out.universal_moment, float)
    crit = np.asarray(out.critical_moments, float)
    marg = np.asarray(out.margin, float)
    for k, c in enumerate(ATTITUDE_COLUMNS):
        cols[c] = att[:, k].copy()
    for k, c in enumerate(FORCE_COLUMNS):
        cols[c] = fn[:, k].copy()
    for k, c in enumerate(CONTACT_COLUMNS):
        cols[c] = contact[:, k].copy()
    for k, c in enumerate(MOMENT_COLUMNS):
        cols[c] = mu[:, k].copy()
    for k, c in enumerate(CRITICAL_COLUMNS):
        cols[c] = crit[:, k].copy()
    for k, c in enumerate(MARGIN_COLUMNS):
        cols[c] = marg[:, k].copy()
    cols["margin_min"] = np.array(out.margin_min, dtype=float)
    return cols


def _support_columns(out: Any) -> dict[str, np.ndarray]:
    """SUPPORT_COLUMNS from a ModelOutput-like batch (empty names where there is no edge): the
    names by lookup (support.support_name of each of the 16 masks, pair_name of each edge code)."""
    from rover_stability.model.support import NO_EDGE, PAIR_NAMES, pair_name, support_name

    mask = np.asarray(out.support, bool).reshape(-1, len(WHEELS))
    code = mask @ (1 << np.arange(len(WHEELS)))
    masks = ((np.arange(1 << len(WHEELS))[:, None] >> np.arange(len(WHEELS))) & 1).astype(bool)
    support_names = np.array([support_name(m) for m in masks], dtype=object)
    edge = np.asarray(out.margin_min_edge).astype(np.intp)
    pair_names = np.array([pair_name(k) for k in range(len(PAIR_NAMES))] + [""], dtype=object)
    edge_names = pair_names[np.where(edge == NO_EDGE, len(PAIR_NAMES), edge)]
    return {"support": support_names[code],
            "margin_min_edge": edge_names,
            "tipping": np.asarray(out.tipping).astype(float)}


def _decomposition_from_output(out: Any, level: np.ndarray) -> dict[str, np.ndarray]:
    parts = {p: np.array(getattr(out, p), dtype=float) for p in MOMENT_PARTS}
    for arr in parts.values():
        arr[level == UNKNOWN] = np.nan
    return parts


def table_from_model(t: Any, out: Any, levels: Any, *,
                     optional: Optional[Mapping[str, Any]] = None, t0: float = math.nan,
                     name: str = "") -> ResultTable:
    """The table of a batch model evaluation.

    t: (N,) s relative to the first stamp; out: a ModelOutput of N samples; levels: (N,)
    stability codes (e.g. RoverModel.levels); optional: OPTIONAL_COLUMNS name -> (N,) values.
    Rows whose level is UNKNOWN get NaN in every numeric cell. The moment decomposition is kept
    in ``decomposition``.
    """
    t = np.array(t, dtype=float)
    level = np.asarray(levels).astype(np.uint8)
    n = len(out)
    if t.shape != (n,) or level.shape != (n,):
        raise ValueError(f"t {t.shape} and levels {level.shape} must both have shape ({n},) of the output")
    cols = {"t": t, **_columns_from_output(out), "level": level}
    cols.update(_check_optional(optional, n))
    if hasattr(out, "support"):
        cols.update(_support_columns(out))
    _blank_unknown(cols, level)
    return ResultTable.from_columns(cols, t0=float(t0), name=name,
                                    decomposition=_decomposition_from_output(out, level))


def table_from_cycles(cycles: Iterable[Any], t0_ns: Optional[int] = None, *,
                      optional: Optional[Mapping[str, Any]] = None, name: str = "") -> ResultTable:
    """The table of pipeline cycles (CycleResult-like: ``stamp_ns`` int ns, ``level`` code,
    ``output`` a one-sample ModelOutput or None). t = (stamp_ns - t0_ns) / 1e9 s (t0_ns default:
    the first cycle's stamp). Cycles without an output, and UNKNOWN cycles, get NaN numeric cells."""
    cycles = list(cycles)
    n = len(cycles)
    stamps = np.array([int(c.stamp_ns) for c in cycles], dtype=np.int64)
    level = np.array([int(c.level) for c in cycles], dtype=np.uint8)
    base = int(t0_ns) if t0_ns is not None else (int(stamps[0]) if n else 0)
    cols: dict[str, np.ndarray] = {"t": (stamps - base) / 1e9, **_nan_columns(n, VALUE_COLUMNS), "level": level}
    parts = {p: np.full((n, 3), np.nan) for p in MOMENT_PARTS}
    support = {"support": np.full(n, "", dtype=object), "margin_min_edge": np.full(n, "", dtype=object),
               "tipping": np.full(n, np.nan)}
    has_support = False
    for i, cycle in enumerate(cycles):
        out = getattr(cycle, "output", None)
        if out is None or level[i] == UNKNOWN:
            continue
        for c, values in _columns_from_output(out).items():
            cols[c][i] = values[0]
        if hasattr(out, "support"):
            has_support = True
            for c, values in _support_columns(out).items():
                support[c][i] = values[0]
        for p in MOMENT_PARTS:
            parts[p][i] = np.asarray(getattr(out, p), float)[0]
    cols.update(_check_optional(optional, n))
    if has_support or not n:
        cols.update(support)
    _blank_unknown(cols, level)
    return ResultTable.from_columns(cols, t0=base * 1e-9, name=name, decomposition=parts)


def table_from_known(t: Any, level: Any, out: Any, known: Any, *,
                     optional: Optional[Mapping[str, Any]] = None, t0: float = math.nan,
                     name: str = "") -> ResultTable:
    """The table of N cycles of which the rows `known` (indices, in order) have the batch
    ModelOutput `out` (one sample per known row); every other row is UNKNOWN-like (NaN numeric
    cells). The same table as table_from_cycles of the same cycles, without a loop over them."""
    t = np.array(t, dtype=float)
    level = np.asarray(level).astype(np.uint8)
    n = t.shape[0]
    idx = np.asarray(known, dtype=np.intp)
    cols: dict[str, np.ndarray] = {"t": t, **_nan_columns(n, VALUE_COLUMNS), "level": level}
    for c, values in _columns_from_output(out).items():
        cols[c][idx] = values
    parts = {p: np.full((n, 3), np.nan) for p in MOMENT_PARTS}
    for p in MOMENT_PARTS:
        parts[p][idx] = np.asarray(getattr(out, p), float)
    cols.update(_check_optional(optional, n))
    if hasattr(out, "support"):                              # as table_from_cycles fills them
        support = {"support": np.full(n, "", dtype=object), "margin_min_edge": np.full(n, "", dtype=object),
                   "tipping": np.full(n, np.nan)}
        for c, values in _support_columns(out).items():
            support[c][idx] = values
        cols.update(support)
    _blank_unknown(cols, level)
    return ResultTable.from_columns(cols, t0=float(t0), name=name, decomposition=parts)


# --- CSV ---------------------------------------------------------------------------------------
def _cell(column: str, value: Any, known: bool = True) -> str:
    if column == "level":
        return LEVEL_NAMES[int(value)]
    if column in TEXT_COLUMNS:
        return str(value)
    v = float(value)
    if column == "time_to_tip" and known:
        # known row: empty = no crossing predicted (+inf); an unknown prediction is spelt out
        if v == math.inf:
            return ""
        if math.isnan(v):
            return "nan"
    if math.isnan(v):
        return ""
    if (column in CONTACT_COLUMNS or column == "tipping") and v in (0.0, 1.0):
        return "1" if v == 1.0 else "0"
    return repr(v)


def write_csv(table: ResultTable, path: str | Path) -> Path:
    """Write the table as CSV: header = the column names, floats in repr precision (they read
    back exactly), NaN as an empty cell, contact as 0/1, level by name; time_to_tip on a known
    row: +inf (no crossing predicted) empty, NaN ``nan``. Returns the path.

    The cells are :func:`_cell`'s, byte for byte (test_results checks whole files against
    write_csv_reference); they are made by runs of columns (:func:`_segment_rows`): a run of
    plain float columns as one block of row texts (:func:`float_rows`), contact/tipping by
    lookup, the others column by column (:func:`_column_cells`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = table.columns
    segments = _segment_rows(table, names)
    with path.open("w", encoding="utf-8", newline="") as stream:
        stream.write(",".join(names) + "\n")
        if len(table):
            stream.write("\n".join(map(",".join, zip(*segments))))
            stream.write("\n")
    return path


def _segment_rows(table: ResultTable, names: Sequence[str]) -> list[list[str]]:
    """Per run of columns of one kind (plain floats, 0/1 flags, any other single column) the
    text of that run in every row."""
    known = table.known
    runs: list[tuple[str, list[str]]] = []
    for c in names:
        values = getattr(table, c)
        kind = "other"
        if values.dtype.kind == "f" and c not in TEXT_COLUMNS and c != "time_to_tip":
            kind = "flag" if c in _FLAG_COLUMNS else "float"
        if runs and runs[-1][0] == kind and kind != "other":
            runs[-1][1].append(c)
        else:
            runs.append((kind, [c]))
    out: list[list[str]] = []
    for kind, cols in runs:
        if kind == "other":
            out.append(_column_cells(cols[0], getattr(table, cols[0]), known))
            continue
        block = np.column_stack([getattr(table, c) for c in cols]) if len(cols) > 1 else \
            np.asarray(getattr(table, cols[0]), float)[:, None]
        out.append(float_rows(block) if kind == "float" else _flag_rows(block, cols))
    return out


def float_rows(block: np.ndarray) -> list[str]:
    """",".join(float_cells(column) ...) of every row of an (n, m) float block: orjson writes
    the whole block (NaN as null, made empty); the rows with a cell it does not write as repr
    (+-inf, the repr band) are mended cell by cell."""
    block = np.ascontiguousarray(block, dtype=np.float64)
    n, m = block.shape
    orjson = _orjson()
    if n == 0:
        return []
    nan = np.isnan(block)
    if nan.all():
        return ["," * (m - 1)] * n
    if orjson is None or m == 1:
        return list(map(",".join, zip(*(float_cells(block[:, k]) for k in range(m))))) if m > 1 \
            else float_cells(block[:, 0])
    try:
        text = orjson.dumps(block, option=orjson.OPT_SERIALIZE_NUMPY)
    except TypeError:                                        # e.g. a byte-swapped array
        text = orjson.dumps(block.tolist())
    # orjson writes NaN (and +-inf) as null: empty, as a NaN cell is (replaced in the rows that
    # have one: usually a few, a pass over the whole text costs as much as the split); then the
    # inf and the repr band cells are mended in their rows
    body = text.decode("ascii")[2:-2]
    nulls = np.flatnonzero((nan | np.isinf(block)).any(axis=1))
    few = nulls.size <= n // 8
    rows = (body if few else body.replace("null", "")).split("],[")
    if few:
        for i in nulls.tolist():
            rows[i] = rows[i].replace("null", "")
    with np.errstate(invalid="ignore"):
        mag = np.abs(block)
        mend = np.isinf(block) | ((mag >= _REPR_BAND[0]) & (mag < _REPR_BAND[1]))
    for i in np.flatnonzero(mend.any(axis=1)).tolist():
        cells = rows[i].split(",")
        row = block[i].tolist()
        for k in np.flatnonzero(mend[i]).tolist():
            cells[k] = repr(row[k])
        rows[i] = ",".join(cells)
    return rows


#: "0"/"1"/"" of a flag cell by its state 0 (0.0), 1 (1.0), 2 (NaN); 3 = any other value.
_FLAG_TEXT = ("0", "1", "")


def _flag_rows(block: np.ndarray, columns: Sequence[str]) -> list[str]:
    """The row texts of a run of contact/tipping columns (n, m): by lookup of the m cells'
    states (0, 1, NaN); a row with any other value through _cell."""
    n, m = block.shape
    state = np.full(block.shape, 3, dtype=np.int64)
    state[block == 0.0] = 0
    state[block == 1.0] = 1
    state[np.isnan(block)] = 2
    if m > 6:                                                # (4**m lookup strings)
        cells = [_column_cells(c, block[:, k], np.ones(n, bool)) for k, c in enumerate(columns)]
        return list(map(",".join, zip(*cells)))
    code = (np.minimum(state, 2) * (3 ** np.arange(m))).sum(axis=1)
    names = [",".join(_FLAG_TEXT[(x // 3 ** k) % 3] for k in range(m)) for x in range(3 ** m)]
    rows = [names[x] for x in code.tolist()]
    for i in np.flatnonzero((state == 3).any(axis=1)).tolist():
        rows[i] = ",".join(_cell(c, v) for c, v in zip(columns, block[i].tolist()))
    return rows


def write_csv_reference(table: ResultTable, path: str | Path) -> Path:
    """write_csv cell by cell through :func:`_cell` (the definition of the CSV's cells; slow:
    the reference the fast writer is tested against)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = table.columns
    known = table.known.tolist()
    columns = [getattr(table, c).tolist() for c in names]
    with path.open("w", encoding="utf-8", newline="") as stream:
        stream.write(",".join(names) + "\n")
        for i in range(len(table)):
            stream.write(",".join(_cell(c, col[i], known[i]) for c, col in zip(names, columns)) + "\n")
    return path


#: Python's repr writes 0 < |v| < 1e-4 in exponent notation with at least two exponent digits
#: ("1e-05", "2.5e-07"); orjson switches at 1e-5 and writes one digit ("2.5e-7"). From 1e-9 down
#: both write the same ("1.2e-17"): only [1e-9, 1e-4) takes repr.
_REPR_BAND = (1e-9, 1e-4)


def _orjson() -> Any:
    try:
        import orjson
    except ImportError:                                      # the repr path (same cells)
        return None
    return orjson


def float_cells(values: np.ndarray) -> list[str]:
    """repr(float(v)) of every value of a 1-D float64 array, NaN as "" (the plain float cell of
    :func:`_cell`).

    Python's repr (the shortest digits that read back exactly, ~0.5 us a value) dominates a
    CSV of 100 000 cells; orjson's float formatter (the same shortest, correctly rounded digits
    in C, ~0.03 us) writes the same text for every finite value outside 1e-9 <= |v| < 1e-4
    (checked on millions of random doubles and the bounds, test_results). The other cells
    (+-inf, that band: _REPR_BAND) are repr'd one by one; without orjson every cell is."""
    arr = np.ascontiguousarray(values, dtype=np.float64)
    nan = np.isnan(arr)
    if nan.all():
        return [""] * arr.size
    orjson = _orjson()
    if orjson is None or arr.ndim != 1:
        cells = [repr(v) for v in arr.tolist()]
    else:
        try:
            text = orjson.dumps(arr, option=orjson.OPT_SERIALIZE_NUMPY)
        except TypeError:                                    # e.g. a byte-swapped array
            text = orjson.dumps(arr.tolist())
        cells = text.decode("ascii")[1:-1].split(",")
        with np.errstate(invalid="ignore"):
            mag = np.abs(arr)
            band = (mag >= _REPR_BAND[0]) & (mag < _REPR_BAND[1])
        for i in np.flatnonzero(band).tolist():
            cells[i] = repr(float(arr[i]))
        for value, text_of in ((math.inf, repr(math.inf)), (-math.inf, repr(-math.inf))):
            for i in np.flatnonzero(arr == value).tolist():  # (time_to_tip: many +inf)
                cells[i] = text_of
    for i in np.flatnonzero(nan).tolist():
        cells[i] = ""
    return cells


#: Float columns whose cells are 0/1 when the value is (else repr, NaN empty).
_FLAG_COLUMNS = frozenset(CONTACT_COLUMNS + ("tipping",))


def _column_cells(column: str, values: np.ndarray, known: np.ndarray) -> list[str]:
    """The CSV cells of one column, as :func:`_cell` writes them (the same strings: the float
    columns by float_cells, then the contact/tipping 0/1 and time_to_tip rules on the rows they
    concern; the level by name; text as str)."""
    arr = np.asarray(values)
    if column == "level":
        names = [LEVEL_NAMES[k] for k in range(max(LEVEL_NAMES) + 1)]
        return [names[v] for v in arr.tolist()]
    if column in TEXT_COLUMNS:
        return list(map(str, arr.tolist()))                  # (_cell: str(value))
    if arr.dtype.kind != "f":
        return [_cell(column, v, bool(k)) for v, k in zip(arr.tolist(), known.tolist())]
    cells = float_cells(arr)
    if column in _FLAG_COLUMNS:
        for i in np.flatnonzero(arr == 1.0).tolist():
            cells[i] = "1"
        for i in np.flatnonzero(arr == 0.0).tolist():
            cells[i] = "0"
    elif column == "time_to_tip":
        for i in np.flatnonzero(known & (arr == math.inf)).tolist():
            cells[i] = ""
        for i in np.flatnonzero(known & np.isnan(arr)).tolist():
            cells[i] = "nan"
    return cells


def _check_header(path: Path, header: list[str]) -> list[str]:
    n = len(COLUMNS)
    if header[:n] != list(COLUMNS):
        raise ResultsError(f"{path}: the header is not the results table's; expected the columns "
                           f"{','.join(COLUMNS)} (then optionally {','.join(OPTIONAL_COLUMNS)}), "
                           f"got {','.join(header)}")
    rest = header[n:]
    order = [c for c in OPTIONAL_COLUMNS if c in rest]
    if rest != order or len(set(rest)) != len(rest):
        raise ResultsError(f"{path}: unexpected trailing columns {rest}; after the contract's "
                           f"columns only {list(OPTIONAL_COLUMNS)} may follow, in that order")
    return header


def _parse_value(path: Path, line: int, column: str, text: str) -> float:
    text = text.strip()
    if text == "":
        if column == "t":
            raise ResultsError(f"{path}:{line}: column 't' is empty")
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise ResultsError(f"{path}:{line}: column {column!r}: {text!r} is not a number") from None
    if (column in CONTACT_COLUMNS or column == "tipping") and value not in (0.0, 1.0):
        raise ResultsError(f"{path}:{line}: column {column!r}: must be 0 or 1, got {text!r}")
    return value


def read_csv(path: str | Path) -> ResultTable:
    """Read a results CSV (as written by write_csv); ResultsError names the file and line of
    any malformed content."""
    path = Path(path)
    try:
        with path.open("r", encoding="utf-8", newline="") as stream:
            rows = list(csv.reader(stream))
    except FileNotFoundError:
        raise ResultsError(f"{path}: no such results file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ResultsError(f"{path}: cannot read the results CSV ({exc})") from None
    while rows and not any(cell.strip() for cell in rows[0]):
        rows = rows[1:]
    if not rows:
        raise ResultsError(f"{path}: empty file, expected the header {','.join(COLUMNS)}")
    header = _check_header(path, [h.strip() for h in rows[0]])
    body = [(i + 2, r) for i, r in enumerate(rows[1:]) if r]
    values: dict[str, list[float]] = {c: [] for c in header}
    for line, row in body:
        if len(row) != len(header):
            raise ResultsError(f"{path}:{line}: {len(row)} cells, the header has {len(header)}")
        for column, text in zip(header, row):
            if column == "level":
                name = text.strip()
                if name not in _NAME_TO_LEVEL:
                    raise ResultsError(f"{path}:{line}: level {name!r} is not one of {list(_NAME_TO_LEVEL)}")
                values[column].append(_NAME_TO_LEVEL[name])
            elif column in TEXT_COLUMNS:
                values[column].append(text.strip())  # type: ignore[arg-type]
            else:
                values[column].append(_parse_value(path, line, column, text))
    cols = {c: np.array(v, dtype=np.uint8 if c == "level" else object if c in TEXT_COLUMNS else float)
            for c, v in values.items()}
    if "time_to_tip" in cols:
        # an empty cell on a known row: no crossing predicted
        empty = np.array([row[header.index("time_to_tip")].strip() == "" for _, row in body], dtype=bool)
        cols["time_to_tip"][empty & (cols["level"] != UNKNOWN)] = math.inf
    return ResultTable.from_columns(cols, source=path, name=_default_name(path))


# --- MCAP output bag ---------------------------------------------------------------------------
def _stamp_ns(msg: Any) -> int:
    return stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)


def _vec(v: Any) -> list[float]:
    return [float(v.x), float(v.y), float(v.z)]


def _bag_target(path: Path) -> Path:
    """What rosbags opens: a bag dir (metadata.yaml) or an .mcap file."""
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return path
        files = sorted(path.glob("*.mcap"))
        if len(files) == 1:
            return files[0]
        raise ResultsError(f"{path}: not a rosbag2 bag (no metadata.yaml"
                           + (f", {len(files)} .mcap files)" if files else ", no .mcap file)"))
    if path.suffix != ".mcap":
        raise ResultsError(f"{path}: not an MCAP file (expected the suffix .mcap)")
    return path


def _read_bag_messages(path: Path) -> tuple[dict[str, list[Any]], list[Any], list[str]]:
    """Messages of the output topics: topic key -> [msg], the criteria msgs, topics present."""
    from rosbags.highlevel import AnyReader

    from rover_stability.bag.typestore import typestore

    target = _bag_target(path)
    found: dict[str, list[Any]] = {key: [] for key in TOPICS}
    criteria: list[Any] = []
    by_topic = {topic: key for key, topic in TOPICS.items()}
    try:
        with AnyReader([target], default_typestore=typestore()) as reader:
            present = sorted({c.topic for c in reader.connections})
            wanted = [c for c in reader.connections
                      if c.topic in by_topic or c.msgtype == CRITERIA_TYPE]
            for conn, _, raw in reader.messages(connections=wanted):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.msgtype == CRITERIA_TYPE:
                    criteria.append(msg)
                else:
                    found[by_topic[conn.topic]].append(msg)
    except ResultsError:
        raise
    except Exception as exc:  # rosbags raises several unrelated types for unreadable bags
        raise ResultsError(f"{path}: cannot read the bag ({type(exc).__name__}: {exc})") from None
    return found, criteria, present


def _queues(msgs: list[Any], extract: Any) -> dict[int, deque]:
    """stamp (ns) -> queue of extracted values, in bag order (duplicate stamps pair up in order)."""
    out: dict[int, deque] = {}
    for msg in msgs:
        out.setdefault(_stamp_ns(msg), deque()).append(extract(msg))
    return out


def _nf_values(msg: Any) -> list[float]:
    return [float(v) for v in msg.normal_force] + [1.0 if bool(v) else 0.0 for v in msg.in_contact]


def _um_values(msg: Any) -> list[float]:
    """moment, its four parts, then the attitude (roll, pitch, yaw) from the message's
    ``geometry_msgs/Vector3 attitude`` field (NaN for a message type without it)."""
    vals = _vec(msg.moment)
    for part in MOMENT_PARTS:
        vals += _vec(getattr(msg, part))
    attitude = getattr(msg, "attitude", None)
    return vals + (_vec(attitude) if attitude is not None else [math.nan] * 3)


def _cm_values(msg: Any) -> list[float]:
    return [float(msg.front), float(msg.rear), float(msg.left), float(msg.right)]


def _criteria_values(msg: Any) -> list[float]:
    return [float(msg.force_angle_min), float(msg.static_margin_min), float(msg.energy_margin_min),
            float(msg.dynamic_margin_min), float(msg.time_to_tip)]


#: Numeric topic key -> (extractor, the columns its first values fill).
_JOINED: dict[str, tuple[Any, tuple[str, ...]]] = {
    "normal_forces": (_nf_values, FORCE_COLUMNS + CONTACT_COLUMNS),
    "universal_moment": (_um_values, MOMENT_COLUMNS),
    "critical_moments": (_cm_values, CRITICAL_COLUMNS),
}


def _margin_columns(margins: list[Any], base_ns: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(stamps ns, columns with t, level and the margins filled, the rest NaN)."""
    n = len(margins)
    stamps = np.array([_stamp_ns(m) for m in margins], dtype=np.int64)
    level = np.array([int(m.level) for m in margins], dtype=np.int64)
    if np.any((level < 0) | (level > UNKNOWN)):
        raise ValueError(f"{TOPICS['margin']} level codes {sorted(set(level.tolist()))} outside "
                         f"{sorted(LEVEL_NAMES)}")
    cols = {"t": (stamps - base_ns) / 1e9, **_nan_columns(n, VALUE_COLUMNS),
            "level": level.astype(np.uint8)}
    for i, m in enumerate(margins):
        for c, v in zip(MARGIN_COLUMNS, m.margin):
            cols[c][i] = float(v)
        cols["margin_min"][i] = float(m.margin_min)
    if margins and hasattr(margins[0], "support"):
        cols["support"] = np.array([str(m.support) for m in margins], dtype=object)
        cols["margin_min_edge"] = np.array([str(m.margin_min_edge) for m in margins], dtype=object)
        cols["tipping"] = np.array([1.0 if bool(m.tipping) else 0.0 for m in margins])
    return stamps, cols


def _join_numeric(found: dict[str, list[Any]], stamps: np.ndarray, cols: dict[str, np.ndarray],
                  parts: dict[str, np.ndarray]) -> dict[str, int]:
    """Fill the numeric topics' columns (and the moment's parts, the attitude if carried) of the
    known rows by header stamp; returns per topic the known rows without a message."""
    level = cols["level"]
    missing = {key: 0 for key in _JOINED}
    for key, (extract, names) in _JOINED.items():
        queues = _queues(found[key], extract)
        for i in np.flatnonzero(level != UNKNOWN):
            queue = queues.get(int(stamps[i]))
            if not queue:
                missing[key] += 1
                continue
            values = queue.popleft()
            for c, v in zip(names, values):
                cols[c][i] = v
            if key == "universal_moment":
                for k, part in enumerate(MOMENT_PARTS):
                    parts[part][i] = values[3 + 3 * k: 6 + 3 * k]
                for c, v in zip(ATTITUDE_COLUMNS, values[15:18]):
                    cols[c][i] = v
    return missing


def _join_criteria(criteria: list[Any], stamps: np.ndarray, level: np.ndarray) -> dict[str, np.ndarray]:
    """The optional columns from StabilityCriteria messages (none when the bag has none)."""
    if not criteria:
        return {}
    queues = _queues(criteria, _criteria_values)
    out = _nan_columns(len(stamps), CRITERIA_COLUMNS)
    for i in np.flatnonzero(level != UNKNOWN):
        queue = queues.get(int(stamps[i]))
        if queue:
            for c, v in zip(CRITERIA_COLUMNS, queue.popleft()):
                out[c][i] = v
    return out


def _join_limits(limits: list[Any], stamps: np.ndarray, level: np.ndarray) -> dict[str, np.ndarray]:
    """The envelope columns from AccelerationLimits messages (none when the bag has none)."""
    if not limits:
        return {}
    queues = _queues(limits, lambda m: [float(m.ax_min), float(m.ax_max), float(m.ay_min), float(m.ay_max)])
    out = _nan_columns(len(stamps), ENVELOPE_COLUMNS)
    for i in np.flatnonzero(level != UNKNOWN):
        queue = queues.get(int(stamps[i]))
        if queue:
            for c, v in zip(ENVELOPE_COLUMNS, queue.popleft()):
                out[c][i] = v
    return out


def table_from_output_bag(path: str | Path, t0: Optional[float] = None) -> ResultTable:
    """The table of an MCAP rosbag2 bag (dir or .mcap file) with the output topics.

    One row per /stability/margin message (sorted by header stamp); /stability/normal_forces,
    /stability/universal_moment and /stability/critical_moments are joined by header stamp
    (duplicate stamps pair up in bag order). UNKNOWN rows keep NaN numeric cells; a known row
    lacking one of the numeric topics keeps its level and gets NaN in that topic's columns
    (counted in ``notes``). t = stamp - t0 (t0 in s; default the first margin stamp).
    roll/pitch/yaw come from UniversalMoment's ``attitude`` (x roll, y pitch, z yaw in rad; NaN
    if the decoded message has no such field).
    ``decomposition`` comes from /stability/universal_moment; the optional columns from
    StabilityCriteria messages (any topic) when the bag has them; ``meta`` holds the margin
    messages' convention and criterion.
    """
    path = Path(path)
    found, criteria, present = _read_bag_messages(path)
    margins = sorted(found["margin"], key=_stamp_ns)
    if not margins:
        raise ResultsError(f"{path}: no {TOPICS['margin']} messages (topics in the bag: {present})")
    base_ns = _stamp_ns(margins[0]) if t0 is None else int(round(float(t0) * 1e9))
    try:
        stamps, cols = _margin_columns(margins, base_ns)
        parts = {p: np.full((len(margins), 3), np.nan) for p in MOMENT_PARTS}
        missing = _join_numeric(found, stamps, cols, parts)
        cols.update(_join_criteria(criteria, stamps, cols["level"]))
        cols.update(_join_limits(found.get("acceleration_limits", []), stamps, cols["level"]))
    except (AttributeError, TypeError, ValueError) as exc:
        raise ResultsError(f"{path}: unexpected message content ({exc})") from None
    _blank_unknown(cols, cols["level"])
    notes = [f"{count} known row(s) without a {TOPICS[key]} message at their stamp: NaN cells"
             for key, count in missing.items() if count]
    known = [m for m in margins if int(m.level) != UNKNOWN] or margins
    meta = {k: str(getattr(known[0], k, "")) for k in ("convention", "criterion")}
    return ResultTable.from_columns(cols, source=path, name=_default_name(path), t0=base_ns / 1e9,
                                    decomposition=parts if found["universal_moment"] else None,
                                    meta=meta, notes=notes)


# --- any results path --------------------------------------------------------------------------
def _default_name(path: Path) -> str:
    """A label for a results path: an evaluate DIR's name for its outputs.csv / outputs bag,
    the bag dir's name for its .mcap file, else the file's stem or the dir's name."""
    path = Path(path)
    if path.is_dir() or path.suffix == "":
        if path.name == OUTPUT_BAG_NAME and (path.parent / CSV_NAME).exists():
            return path.parent.name
        return path.name
    if path.name == CSV_NAME:
        return path.parent.name or path.stem
    if path.suffix == ".mcap" and (path.parent / "metadata.yaml").is_file():
        return _default_name(path.parent)
    return path.stem


def _is_bag(path: Path) -> bool:
    return path.is_dir() and ((path / "metadata.yaml").is_file() or any(path.glob("*.mcap")))


def _attach_decomposition(table: ResultTable, bag: Path) -> None:
    """Give a CSV table the moment decomposition of the evaluate DIR's outputs bag when the
    bag's rows are the CSV's (same count, levels and margins); else leave a note."""
    try:
        other = table_from_output_bag(bag)
    except ResultsError as exc:
        table.notes.append(f"outputs bag not used for the moment decomposition: {exc}")
        return
    same = (len(other) == len(table) and np.array_equal(other.level, table.level)
            and np.allclose(other.margin_min, table.margin_min, rtol=1e-9, atol=1e-12, equal_nan=True))
    if same and other.decomposition is not None:
        table.decomposition = other.decomposition
        table.meta.update(other.meta)
    elif not same:
        table.notes.append(f"{bag}: rows differ from {table.source}; its decomposition is not used")


def load_results(path: str | Path) -> ResultTable:
    """Results from an evaluate output DIR (its outputs.csv, with the moment decomposition of
    its outputs bag when present; else the outputs bag), a CSV file, or an MCAP bag (dir or
    .mcap file). ResultsError names the path when it is none of these or is malformed."""
    path = Path(path)
    if not path.exists():
        raise ResultsError(f"{path}: no such results file or directory")
    if path.is_dir():
        csv_path, bag = path / CSV_NAME, path / OUTPUT_BAG_NAME
        if csv_path.is_file():
            table = read_csv(csv_path)
            if _is_bag(bag):
                _attach_decomposition(table, bag)
            table.name = path.name
            return table
        if _is_bag(path):
            return table_from_output_bag(path)
        if _is_bag(bag):
            table = table_from_output_bag(bag)
            table.name = path.name
            return table
        raise ResultsError(f"{path}: neither an evaluate output directory ({CSV_NAME} or "
                           f"{OUTPUT_BAG_NAME}/) nor a rosbag2 bag (metadata.yaml or one .mcap)")
    if path.suffix == ".csv":
        return read_csv(path)
    if path.suffix == ".mcap":
        return table_from_output_bag(path)
    raise ResultsError(f"{path}: unknown results format (expected a .csv file, an .mcap file or a directory)")
