"""Figures and a summary of one or more runs, like the thesis's chapter 5.

:func:`make_report` reads each results path (:func:`rover_stability.results.table.load_results`: an
evaluate output DIR, a results CSV, an MCAP bag dir or file; ResultTable objects are accepted
too), overlays the runs in black, green, blue (the thesis's colours; then red, magenta, ...) and
writes into ``out`` (created if needed; an existing directory is fine: the report overwrites its
own files, listed in :data:`FIGURE_FILES` and :data:`SUMMARY_FILE`, deletes its own figure files
that this report skips, and leaves every other file alone):

* ``fig5_2_attitude.png`` — roll, pitch, yaw vs t (Fig. 5.2); skipped when no run carries the
  attitude (CSV columns, or UniversalMoment.attitude in a bag; all NaN = none);
* ``fig5_3_normal_forces.png`` — the four wheels' normal forces (Fig. 5.3);
* ``fig5_4_moments_lateral_y.png`` — universal moment about the lateral axis y (REP 103; the
  thesis's z_U) with the front/rear critical moments dashed (Figs 5.4, 5.21, 5.28);
* ``fig5_5_moments_longitudinal_x.png`` — about the longitudinal axis x (the thesis's y_U) with
  the left/right critical moments (Figs 5.5, 5.13);
* ``fig5_7_decomposition.png`` — the universal moment's parts: gravity, inertial, ground normal
  forces, joint torques, about x, y, z (Figs 5.7-5.9, 5.14); skipped when no run provides them
  (a CSV does not; an outputs bag's /stability/universal_moment or an evaluate DIR with its
  outputs bag does);
* ``margins.png`` — minimum margin with each run's level as a coloured strip;
* ``margins_edges.png`` — the margin of each edge;
* ``advice_margin.png`` — when an ``advice.csv`` (``rover-stability advise BAG --out DIR`` into
  the run's evaluate DIR) lies beside a run: its minimum margin per weight as recorded and with
  the configuration advisor's configuration at each cycle (docs/advisor.md);
* ``summary.md`` — per run: first WARN and ALARM time, per-wheel loss-of-contact intervals,
  minimum margin with its edge and time (:meth:`Summary.to_markdown`);
* ``report.html`` — the same as one self-contained page (:mod:`rover_stability.tools.html_page`):
  the runs as a sortable table, the loss-of-contact intervals, the figures inline, a link to
  summary.md.

A fleet (an evaluate OUTDIR with fleet.csv) has its own page: :mod:`rover_stability.tools.fleet_report`.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np

from rover_stability.model.frames import EDGES, WHEELS
from rover_stability.model.margins import ALARM, LEVEL_NAMES, OK, UNKNOWN, WARN
from rover_stability.model.support import PAIR_NAMES
from rover_stability.results.table import (
    ATTITUDE_COLUMNS,
    CONTACT_COLUMNS,
    MARGIN_COLUMNS,
    MOMENT_PARTS,
    ResultTable,
    load_results,
)

__all__ = ["FIGURE_DESCRIPTIONS", "FIGURE_FILES", "RUN_COLOURS", "RunSummary", "SUMMARY_FILE", "Summary",
           "contact_loss_intervals", "make_report", "summarize_run"]

#: Figure key -> file name in the report directory.
FIGURE_FILES: dict[str, str] = {
    "attitude": "fig5_2_attitude.png",
    "normal_forces": "fig5_3_normal_forces.png",
    "moments_lateral": "fig5_4_moments_lateral_y.png",
    "moments_longitudinal": "fig5_5_moments_longitudinal_x.png",
    "decomposition": "fig5_7_decomposition.png",
    "margins": "margins.png",
    "margins_edges": "margins_edges.png",
}
#: The advisor's figure (written only when an advice.csv lies beside a run; not in FIGURE_FILES).
ADVICE_FIGURE = "advice_margin.png"
#: What each figure shows (the summary's figure list).
FIGURE_DESCRIPTIONS: dict[str, str] = {
    "advice": "minimum margin per weight as recorded and with the advisor's configuration (m) — docs/advisor.md",
    "attitude": "platform roll, pitch, yaw (deg) — Fig. 5.2",
    "normal_forces": "normal forces on the four wheels (N) — Fig. 5.3",
    "moments_lateral": "universal moment about y with the front/rear critical moments (N·m) — Figs 5.4, 5.21, 5.28",
    "moments_longitudinal": "universal moment about x with the left/right critical moments (N·m) — Figs 5.5, 5.13",
    "decomposition": "the universal moment's parts about x, y, z (N·m) — Figs 5.7-5.9, 5.14",
    "margins": "minimum margin (N·m) and each run's level",
    "margins_edges": "margin per edge (N·m)",
}
SUMMARY_FILE = "summary.md"
#: Run colours in order: the thesis's black, green, blue, then more.
RUN_COLOURS: tuple[str, ...] = ("black", "green", "blue", "red", "magenta", "darkorange",
                                "cyan", "saddlebrown", "grey", "olive")
LEVEL_COLOURS: dict[int, str] = {OK: "#b9e3b9", WARN: "#ffd27a", ALARM: "#ff8a8a", UNKNOWN: "#c8c8c8"}
WHEEL_TITLES: dict[str, str] = {"rf": "RF (right front)", "rr": "RR (right rear)",
                                "lf": "LF (left front)", "lr": "LR (left rear)"}
PART_TITLES: dict[str, str] = {
    "moment_gravity": "link weights (Fig. 5.7)",
    "moment_inertial": "inertial loads (Fig. 5.8)",
    "moment_normal": "ground normal forces (Fig. 5.9)",
    "moment_joint_torque": "joint torques (Fig. 5.14)",
}
AXIS_NAMES: tuple[str, str, str] = ("x (longitudinal; thesis y_U)", "y (lateral; thesis z_U)",
                                    "z (up; thesis x_U)")
_DPI = 110

Interval = tuple[float, float]
ResultsArg = Union[str, Path, ResultTable]


# --- summary -----------------------------------------------------------------------------------
@dataclass
class RunSummary:
    """The numbers of one run. Times are the table's t (s); None where the event never occurs.

    first_warn: t of the first row whose level is WARN or worse (WARN or ALARM);
    first_alarm: t of the first ALARM row;
    contact_loss: wheel (frames.WHEELS) -> closed intervals [t_first, t_last] of consecutive
      rows with contact 0 while the level is not UNKNOWN (an UNKNOWN row ends an interval);
    min_margin: the smallest margin_min (N*m) over the rows, min_margin_edge the edge whose
      margin it is (frames.EDGES name, or the diagonal's name, e.g. rr-lf, when the table's
      margin_min_edge is a diagonal of the support polygon), min_margin_time its t (the first row when it repeats).
    """

    label: str
    source: str
    rows: int
    known_rows: int
    t_start: float
    t_end: float
    first_warn: Optional[float]
    first_alarm: Optional[float]
    contact_loss: dict[str, list[Interval]]
    min_margin: Optional[float]
    min_margin_edge: Optional[str]
    min_margin_time: Optional[float]
    has_attitude: bool
    has_decomposition: bool
    meta: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


@dataclass
class Summary:
    """The report: per-run summaries, the figures written (key -> path), the figures skipped
    (key -> why) and the runs left out of a figure that was written (key -> labels)."""

    out: Path
    runs: list[RunSummary]
    figures: dict[str, Path] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    omitted: dict[str, list[str]] = field(default_factory=dict)

    @property
    def summary_path(self) -> Path:
        return self.out / SUMMARY_FILE

    def run(self, label: str) -> RunSummary:
        for r in self.runs:
            if r.label == label:
                return r
        raise KeyError(f"no run {label!r}; the runs are {[r.label for r in self.runs]}")

    def to_markdown(self) -> str:
        lines = ["# Stability report", "", "## Runs", "",
                 "| run | source | rows (known) | t (s) | first WARN (s) | first ALARM (s) "
                 "| min margin (N·m) | edge | at t (s) |",
                 "|---|---|---|---|---|---|---|---|---|"]
        for r in self.runs:
            lines.append(f"| {r.label} | `{r.source}` | {r.rows} ({r.known_rows}) "
                         f"| {_fmt_t(r.t_start)}–{_fmt_t(r.t_end)} | {_fmt_t(r.first_warn)} "
                         f"| {_fmt_t(r.first_alarm)} | {_fmt_num(r.min_margin)} "
                         f"| {r.min_margin_edge or '—'} | {_fmt_t(r.min_margin_time)} |")
        lines += ["", "First WARN: the first row at WARN or worse. Margins: the moment of the applied load "
                  "about the edge of the support polygon (physical convention; thesis: critical minus universal "
                  "moment about the edge's axis), positive = stable, 0 or below = tipping.", "",
                  "## Loss of contact", "",
                  "Intervals of consecutive rows with contact 0 while the level is not UNKNOWN "
                  "(first to last sample time).", ""]
        for r in self.runs:
            lines.append(f"- **{r.label}**: " + _contact_text(r.contact_loss))
        lines += ["", "## Figures", ""]
        for k, p in self.figures.items():
            left_out = self.omitted.get(k)
            extra = f" (without {', '.join(left_out)}: not in the results)" if left_out else ""
            lines.append(f"- `{p.name}`: {FIGURE_DESCRIPTIONS[k]}{extra}")
        lines += [f"- `{FIGURE_FILES[k]}`: skipped — {why}" for k, why in self.skipped.items()]
        notes = [(r.label, n) for r in self.runs for n in r.notes]
        meta = [(r.label, r.meta) for r in self.runs if any(r.meta.values())]
        if notes or meta:
            lines += ["", "## Notes", ""]
            lines += [f"- {label}: " + ", ".join(f"{k}: {v}" for k, v in m.items() if v) for label, m in meta]
            lines += [f"- {label}: {n}" for label, n in notes]
        return "\n".join(lines) + "\n"


def _fmt_t(t: Optional[float]) -> str:
    if t is None or not math.isfinite(t):
        return "—"
    text = f"{t:.6f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _fmt_num(v: Optional[float]) -> str:
    return "—" if v is None or not math.isfinite(v) else f"{v + 0.0:.4g}"  # + 0.0: no "-0"


def _contact_text(loss: dict[str, list[Interval]]) -> str:
    parts = []
    for wheel in WHEELS:
        spans = loss.get(wheel, [])
        if spans:
            parts.append(f"{wheel.upper()} " + ", ".join(f"[{_fmt_t(a)}, {_fmt_t(b)}] s" for a, b in spans))
    return "; ".join(parts) if parts else "all wheels in contact throughout"


def contact_loss_intervals(t: np.ndarray, contact: np.ndarray, level: np.ndarray) -> list[Interval]:
    """Closed intervals [t_first, t_last] of consecutive rows with contact == 0 and a level
    other than UNKNOWN."""
    lost = (np.asarray(contact) == 0) & (np.asarray(level) != UNKNOWN)
    out: list[Interval] = []
    start: Optional[int] = None
    for i, flag in enumerate(lost):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            out.append((float(t[start]), float(t[i - 1])))
            start = None
    if start is not None:
        out.append((float(t[start]), float(t[len(lost) - 1])))
    return out


def _first_time(t: np.ndarray, mask: np.ndarray) -> Optional[float]:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


#: The support polygon's diagonals (model/support.py): not one of the named sides.
DIAGONAL_NAMES = frozenset(PAIR_NAMES[4:])


def _min_margin(table: ResultTable) -> tuple[Optional[float], Optional[str], Optional[float]]:
    mm = table.margin_min
    finite = np.isfinite(mm)
    if not finite.any():
        return None, None, None
    i = int(np.flatnonzero(finite)[np.argmin(mm[finite])])
    edges = table.stack(MARGIN_COLUMNS)[i]
    edge = EDGES[int(np.nanargmin(edges))] if np.isfinite(edges).any() else None
    if table.margin_min_edge is not None and table.margin_min_edge[i] in DIAGONAL_NAMES:
        edge = str(table.margin_min_edge[i])          # a diagonal of the support polygon
    return float(mm[i]), edge, float(table.t[i])


def summarize_run(table: ResultTable, label: str) -> RunSummary:
    """The summary numbers of one table (see RunSummary)."""
    t, level = table.t, table.level
    loss = {w: contact_loss_intervals(t, table.column(c), level) for w, c in zip(WHEELS, CONTACT_COLUMNS)}
    value, edge, when = _min_margin(table)
    return RunSummary(
        label=label, source=str(table.source) if table.source is not None else "(in memory)",
        rows=len(table), known_rows=int(np.count_nonzero(table.known)),
        t_start=float(t[0]) if len(t) else math.nan, t_end=float(t[-1]) if len(t) else math.nan,
        first_warn=_first_time(t, (level == WARN) | (level == ALARM)),
        first_alarm=_first_time(t, level == ALARM),
        contact_loss=loss, min_margin=value, min_margin_edge=edge, min_margin_time=when,
        has_attitude=table.has_attitude, has_decomposition=table.decomposition is not None,
        meta=dict(table.meta), notes=list(table.notes))


# --- figures -----------------------------------------------------------------------------------
@dataclass
class _Run:
    table: ResultTable
    label: str
    colour: str
    width: float = 1.3  # earlier runs wider, so that coinciding curves stay visible


def _figure(nrows: int, ncols: int, size: tuple[float, float], **kw: Any) -> tuple[Any, np.ndarray]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=_DPI, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _y_floor(axes: np.ndarray, floor: float, relative: float = 1e-3) -> None:
    """Keep each axis's y span at least 2 * max(floor, relative * the figure's largest |y|), so
    that round-off (1e-15 N*m where a value is zero) does not fill a panel as if it were data."""
    data = {ax: np.concatenate([np.asarray(line.get_ydata(), float) for line in ax.get_lines()] or [np.zeros(0)])
            for ax in axes.flat}
    finite = [d[np.isfinite(d)] for d in data.values()]
    scale = max((float(np.max(np.abs(d))) for d in finite if d.size), default=0.0)
    half = max(floor, relative * scale)
    for ax, d in data.items():
        d = d[np.isfinite(d)]
        if d.size and float(d.max() - d.min()) < 2 * half:
            mid = 0.5 * float(d.max() + d.min())
            ax.set_ylim(mid - 1.1 * half, mid + 1.1 * half)


def _finish(fig: Any, axes: np.ndarray, path: Path, title: str, runs: Sequence[_Run],
            extra_handles: Sequence[Any] = (), floor: float = 0.0) -> Path:
    from matplotlib.lines import Line2D

    if floor > 0:
        _y_floor(axes, floor)
    for ax in axes.flat:
        ax.grid(True, color="0.85", linewidth=0.6)
        ax.ticklabel_format(axis="y", useOffset=False)
    for ax in axes[-1]:
        ax.set_xlabel("time t (s)")
    fig.suptitle(title, fontsize=12)
    handles = [Line2D([], [], color=r.colour, label=r.label) for r in runs] + list(extra_handles)
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 6), fontsize=9,
               frameon=False)
    fig.savefig(path)
    return path


def _plot_attitude(runs: Sequence[_Run], path: Path) -> Path:
    fig, axes = _figure(3, 1, (9, 7), sharex=True)
    names = ("roll about x", "pitch about y", "yaw about z")
    for ax, col, name in zip(axes[:, 0], ATTITUDE_COLUMNS, names):
        for r in runs:
            ax.plot(r.table.t, np.degrees(r.table.column(col)), color=r.colour, linewidth=r.width)
        ax.set_ylabel(f"{name} (deg)")
    return _finish(fig, axes, path, "Platform attitude, REP 103 roll/pitch/yaw (deg) — cf. thesis Fig. 5.2",
                   runs, floor=1.0)


def _plot_normal_forces(runs: Sequence[_Run], path: Path) -> Path:
    fig, axes = _figure(2, 2, (10, 6.5), sharex=True, sharey=True)
    layout = (("lf", "rf"), ("lr", "rr"))  # seen from above, forward up: left wheels on the left
    for row, wheels in zip(axes, layout):
        for ax, wheel in zip(row, wheels):
            for r in runs:
                ax.plot(r.table.t, r.table.column(f"fn_{wheel}"), color=r.colour, linewidth=r.width)
            ax.set_title(WHEEL_TITLES[wheel], fontsize=10)
            ax.set_ylabel("normal force (N)")
            ax.axhline(0.0, color="0.4", linewidth=0.6)
    return _finish(fig, axes, path, "Normal forces on the wheels (N) — cf. thesis Fig. 5.3", runs)


def _style_handles(styles: Sequence[tuple[str, str]]) -> list[Any]:
    from matplotlib.lines import Line2D

    return [Line2D([], [], color="0.35", linestyle=ls, label=label) for ls, label in styles]  # type: ignore[arg-type]


def _plot_moments(runs: Sequence[_Run], path: Path, moment: str, crits: tuple[str, str],
                  title: str, ylabel: str) -> Path:
    fig, axes = _figure(1, 1, (10, 5.5))
    ax = axes[0, 0]
    styles = (("-", f"universal moment $\\mu_{moment[-1]}$"), ("--", f"critical, {crits[0].split('_')[1]} edge"),
              ("-.", f"critical, {crits[1].split('_')[1]} edge"))
    for r in runs:
        ax.plot(r.table.t, r.table.column(moment), color=r.colour, linestyle="-", linewidth=r.width)
        for (ls, _), col in zip(styles[1:], crits):
            ax.plot(r.table.t, r.table.column(col), color=r.colour, linestyle=ls, linewidth=0.8 * r.width)
    ax.set_ylabel(ylabel)
    return _finish(fig, axes, path, title, runs, _style_handles(styles), floor=0.1)


def _plot_decomposition(runs: Sequence[_Run], path: Path) -> Path:
    fig, axes = _figure(3, 4, (14, 8.5), sharex=True)
    for j, part in enumerate(MOMENT_PARTS):
        axes[0, j].set_title(PART_TITLES[part], fontsize=10)
        for k in range(3):
            ax = axes[k, j]
            for r in runs:
                assert r.table.decomposition is not None
                ax.plot(r.table.t, r.table.decomposition[part][:, k], color=r.colour, linewidth=r.width)
            if j == 0:
                ax.set_ylabel(f"about {AXIS_NAMES[k]}\n(N·m)", fontsize=9)
    return _finish(fig, axes, path, "Parts of the universal moment at the platform (N·m), REP 103 axes "
                   "— cf. thesis Figs 5.7, 5.8, 5.9, 5.14", runs, floor=0.01)


def _level_segments(t: np.ndarray, level: np.ndarray) -> list[tuple[float, float, int]]:
    """(start, end, level) spans: each row holds until the next row's t."""
    if len(t) == 0:
        return []
    step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    ends = np.append(t[1:], t[-1] + step)
    out: list[tuple[float, float, int]] = []
    start = 0
    for i in range(1, len(t) + 1):
        if i == len(t) or level[i] != level[start]:
            out.append((float(t[start]), float(ends[i - 1]), int(level[start])))
            start = i
    return out


def _plot_margins(runs: Sequence[_Run], path: Path) -> Path:
    from matplotlib.patches import Patch

    heights = [4.0] + [0.45] * len(runs)
    fig, axes = _figure(1 + len(runs), 1, (10, 4.5 + 0.45 * len(runs)), sharex=True,
                        gridspec_kw={"height_ratios": heights})
    ax = axes[0, 0]
    for r in runs:
        ax.plot(r.table.t, r.table.margin_min, color=r.colour, linewidth=r.width)
    ax.axhline(0.0, color="red", linewidth=0.8, linestyle=":")
    ax.set_ylabel("minimum margin (N·m)")
    for strip, r in zip(axes[1:, 0], runs):
        for a, b, lv in _level_segments(r.table.t, r.table.level):
            strip.axvspan(a, b, color=LEVEL_COLOURS[lv], linewidth=0)
        strip.set_yticks([])
        strip.set_ylabel(r.label, rotation=0, ha="right", va="center", fontsize=9, color=r.colour)
    patches = [Patch(color=LEVEL_COLOURS[c], label=f"level {LEVEL_NAMES[c]}") for c in sorted(LEVEL_COLOURS)]
    return _finish(fig, axes, path, "Minimum stability margin (N·m, positive = stable) and the alarm "
                   "level of each run", runs, patches)


def _plot_margin_edges(runs: Sequence[_Run], path: Path) -> Path:
    fig, axes = _figure(2, 2, (10, 6.5), sharex=True, sharey=True)
    for ax, col, edge in zip(axes.flat, MARGIN_COLUMNS, EDGES):
        for r in runs:
            ax.plot(r.table.t, r.table.column(col), color=r.colour, linewidth=r.width)
        ax.axhline(0.0, color="red", linewidth=0.8, linestyle=":")
        axis = "y" if edge in ("front", "rear") else "x"
        ax.set_title(f"tipping over the {edge} edge (about {axis})", fontsize=10)
        ax.set_ylabel("margin (N·m)")
    return _finish(fig, axes, path, "Stability margin per side: moment of the load about the edge (physical) or "
                   "critical minus universal moment (thesis) (N·m, positive = stable)", runs)


def _write_figures(runs: Sequence[_Run], out: Path) -> tuple[dict[str, Path], dict[str, str]]:
    figures: dict[str, Path] = {}
    skipped: dict[str, str] = {}
    target = {key: out / name for key, name in FIGURE_FILES.items()}
    with_att = [r for r in runs if r.table.has_attitude]
    if with_att:
        figures["attitude"] = _plot_attitude(with_att, target["attitude"])
    else:
        skipped["attitude"] = ("no run carries the attitude (roll/pitch/yaw are empty, and so is "
                               "UniversalMoment.attitude in a bag)")
    figures["normal_forces"] = _plot_normal_forces(runs, target["normal_forces"])
    figures["moments_lateral"] = _plot_moments(
        runs, target["moments_lateral"], "mu_y", ("crit_front", "crit_rear"),
        "Universal vs critical moments about the lateral axis y (REP 103; thesis z_U), N·m — "
        "cf. thesis Figs 5.4, 5.21, 5.28", "moment about y (N·m)")
    figures["moments_longitudinal"] = _plot_moments(
        runs, target["moments_longitudinal"], "mu_x", ("crit_left", "crit_right"),
        "Universal vs critical moments about the longitudinal axis x (REP 103; thesis y_U), N·m — "
        "cf. thesis Figs 5.5, 5.13", "moment about x (N·m)")
    with_parts = [r for r in runs if r.table.decomposition is not None]
    if with_parts:
        figures["decomposition"] = _plot_decomposition(with_parts, target["decomposition"])
    else:
        skipped["decomposition"] = ("no run provides the universal moment's parts (a results CSV has "
                                    "none; give the outputs bag or the evaluate DIR with it)")
    figures["margins"] = _plot_margins(runs, target["margins"])
    figures["margins_edges"] = _plot_margin_edges(runs, target["margins_edges"])
    for key in skipped:
        target[key].unlink(missing_ok=True)  # a stale figure of an earlier report would mislead
    advised = [(r, a) for r in runs if (a := _advice_beside(r.table)) is not None]
    if advised:
        figures["advice"] = _plot_advice(advised, out / ADVICE_FIGURE)
    else:
        (out / ADVICE_FIGURE).unlink(missing_ok=True)
    return figures, skipped


def _advice_beside(table: ResultTable) -> Optional[dict[str, np.ndarray]]:
    """The columns of the advice.csv in the run's directory (the evaluate DIR, or the folder of
    its CSV or bag), or None."""
    from rover_stability.tools.advise import ADVICE_CSV, read_advice_csv

    if table.source is None:
        return None
    src = Path(table.source)
    path = (src if src.is_dir() else src.parent) / ADVICE_CSV
    if not path.is_file():
        return None
    try:
        return read_advice_csv(path)
    except (ValueError, OSError):
        return None


def _plot_advice(advised: Sequence[tuple[_Run, dict[str, np.ndarray]]], path: Path) -> Path:
    from matplotlib.lines import Line2D

    fig, axes = _figure(1, 1, (10, 4.5))
    ax = axes[0, 0]
    for r, a in advised:
        ax.plot(a["t"], a["margin_min_per_weight"], color=r.colour, linewidth=r.width)
        ax.plot(a["t"], a["advised_margin_min_per_weight"], color=r.colour, linewidth=r.width, linestyle="--")
    ax.axhline(0.0, color="red", linewidth=0.8, linestyle=":")
    ax.set_ylabel("minimum margin per weight (m)")
    styles = [Line2D([], [], color="0.3", label="recorded"), Line2D([], [], color="0.3", linestyle="--",
                                                                     label="advised configuration")]
    return _finish(fig, axes, path, "Minimum margin as recorded and at the configuration advisor's "
                   "configuration (m, positive = stable)", [r for r, _ in advised], styles)


#: Figures that draw only the runs having their data.
_PARTIAL: dict[str, Any] = {"attitude": lambda t: t.has_attitude,
                            "decomposition": lambda t: t.decomposition is not None}


# --- the report --------------------------------------------------------------------------------
def _labels(tables: Sequence[ResultTable], labels: Optional[Sequence[str]]) -> list[str]:
    if labels is not None:
        if len(labels) != len(tables):
            raise ValueError(f"{len(labels)} labels for {len(tables)} results")
        return [str(x) for x in labels]
    names = [t.name or f"run {i + 1}" for i, t in enumerate(tables)]
    return [n if names.count(n) == 1 else f"{n} ({i + 1})" for i, n in enumerate(names)]


def make_report(results: Sequence[ResultsArg], out: Path | str,
                labels: Optional[Sequence[str]] = None) -> Summary:
    """Write the figures and summary.md of the runs into ``out``; returns the Summary.

    results: paths for :func:`load_results` (or ResultTable objects); labels: one per result
    (default: the results' names). ``out`` may exist: only the report's own files are
    overwritten (or removed when their figure is skipped). Raises results.ResultsError on bad
    input and ValueError on a label count that does not match.
    """
    if not results:
        raise ValueError("make_report needs at least one results path")
    tables = [r if isinstance(r, ResultTable) else load_results(r) for r in results]
    names = _labels(tables, labels)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [_Run(t, n, RUN_COLOURS[i % len(RUN_COLOURS)], 1.3 + 0.6 * min(len(tables) - 1 - i, 3))
            for i, (t, n) in enumerate(zip(tables, names))]
    figures, skipped = _write_figures(runs, out)
    omitted = {key: [r.label for r in runs if not has(r.table)] for key, has in _PARTIAL.items()
               if key in figures and not all(has(r.table) for r in runs)}
    summary = Summary(out=out, runs=[summarize_run(t, n) for t, n in zip(tables, names)],
                      figures=figures, skipped=skipped, omitted=omitted)
    summary.summary_path.write_text(summary.to_markdown(), encoding="utf-8")
    write_html(summary)
    return summary


def write_html(summary: Summary) -> Path:
    """``report.html`` of a report: the runs table (sortable), loss of contact, the figures
    inline, a link to summary.md."""
    from rover_stability.tools import html_page as hp

    cols = [hp.Column("label", "run", text=True), hp.Column("source", "source", text=True),
            hp.Column("rows", "rows"), hp.Column("known_rows", "known rows"),
            hp.Column("t_start", "t start (s)"), hp.Column("t_end", "t end (s)"),
            hp.Column("first_warn", "first WARN (s)"), hp.Column("first_alarm", "first ALARM (s)"),
            hp.Column("min_margin", "min margin (N·m)", fmt="{:.4g}"),
            hp.Column("min_margin_edge", "edge", text=True), hp.Column("min_margin_time", "at t (s)")]
    rows = [{"label": r.label, "source": r.source, "rows": r.rows, "known_rows": r.known_rows,
             "t_start": r.t_start, "t_end": r.t_end, "first_warn": r.first_warn, "first_alarm": r.first_alarm,
             "min_margin": r.min_margin, "min_margin_edge": r.min_margin_edge or "",
             "min_margin_time": r.min_margin_time} for r in summary.runs]
    contact = "".join(f"<li><b>{hp.esc(r.label)}</b>: {hp.esc(_contact_text(r.contact_loss))}</li>"
                      for r in summary.runs)
    figures = "".join(hp.figure(p, FIGURE_DESCRIPTIONS[k]) for k, p in summary.figures.items())
    skipped = "".join(f"<li><code>{hp.esc(FIGURE_FILES[k])}</code>: skipped — {hp.esc(why)}</li>"
                      for k, why in summary.skipped.items())
    sections = [
        "<h2>Runs</h2>", hp.sortable_table(cols, rows, table_id="runs"),
        "<p>First WARN: the first row at WARN or worse. Margins: the moment of the applied load about the "
        "edge of the support polygon (physical convention; thesis: critical minus universal moment about "
        "the edge's axis), positive = stable, 0 or below = tipping. Text version: "
        f'<a href="{SUMMARY_FILE}">{SUMMARY_FILE}</a>.</p>',
        "<h2>Loss of contact</h2>", f"<ul>{contact}</ul>",
        "<h2>Figures</h2>", figures, f"<ul>{skipped}</ul>" if skipped else "",
    ]
    return hp.write_page(summary.out / hp.REPORT_HTML, "Stability report", sections)
