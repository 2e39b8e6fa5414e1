"""The report of a fleet: ``rover-stability report OUTDIR`` on an evaluate OUTDIR with fleet.csv.

Writes into ``out`` (default OUTDIR itself):

* ``fleet_min_margin.png`` — the minimum margin (N*m) of each bag, the worst bags first (a
  failed bag is marked, without a bar);
* ``fleet_levels.png`` — the share of time at each level per bag, same order;
* ``report.html`` — one self-contained page (:mod:`rover_stability.tools.html_page`): the fleet
  table (fleet.csv's rows, worst first: failed bags, then by increasing minimum margin;
  sortable by any column), each bag linked to its own report, the fleet figures inline;

and for each evaluated bag its single-bag report in ``OUTDIR/<bag>/report/`` (figures,
summary.md and report.html; :func:`rover_stability.tools.report.make_report`), which the table
links (bag name -> its report.html, "summary" -> its summary.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rover_stability.tools import html_page as hp
from rover_stability.tools.fleet import FLEET_CSV, read_fleet_csv

FLEET_FIGURES: dict[str, str] = {"min_margin": "fleet_min_margin.png", "levels": "fleet_levels.png"}
BAG_REPORT_DIR = "report"


@dataclass
class FleetReport:
    out: Path
    rows: list[dict[str, Any]]
    figures: dict[str, Path] = field(default_factory=dict)
    bag_reports: dict[str, Path] = field(default_factory=dict)

    @property
    def html(self) -> Path:
        return self.out / hp.REPORT_HTML

    def to_text(self) -> str:
        failed = [r for r in self.rows if r["error"]]
        lines = [f"fleet report: {len(self.rows)} bags ({len(failed)} failed), worst first:"]
        for r in self.rows[:10]:
            if r["error"]:
                lines.append(f"  {r['bag']}: FAILED {r['error']}")
            else:
                lines.append(f"  {r['bag']}: min margin {_num(r['min_margin'])} N*m at the "
                             f"{r['min_margin_edge'] or '-'} edge, ALARM {_share(r['share_alarm'])}")
        return "\n".join(lines) + "\n"


def _num(v: float | None) -> str:
    return "—" if v is None or not math.isfinite(v) else f"{v + 0.0:.4g}"


def _share(v: float | None) -> str:
    return "—" if v is None else f"{100 * v:.1f} %"


def worst_first(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Failed bags first, then by increasing minimum margin (a bag without one after those)."""
    def key(r: dict[str, Any]) -> tuple[int, float, str]:
        m = r["min_margin"]
        return (0 if r["error"] else 1, m if m is not None else math.inf, r["bag"])
    return sorted(rows, key=key)


def _plot_min_margin(rows: list[dict[str, Any]], path: Path) -> Path:
    from matplotlib.figure import Figure

    n = len(rows)
    fig = Figure(figsize=(9, 1.5 + 0.28 * n), dpi=110, layout="constrained")
    ax = fig.subplots()
    y = np.arange(n)[::-1]
    values = [r["min_margin"] if r["min_margin"] is not None else np.nan for r in rows]
    colours = ["#ff8a8a" if (v is not None and v <= 0) else "#7aa6d6" for v in values]
    ax.barh(y, np.nan_to_num(values), color=colours)
    for yi, r in zip(y, rows):
        if r["error"]:
            ax.text(0, yi, "  failed", va="center", color="red", fontsize=8)
    ax.set_yticks(y, [r["bag"] for r in rows], fontsize=8)
    ax.axvline(0.0, color="red", linewidth=0.8, linestyle=":")
    ax.set_xlabel("minimum margin over the bag (N·m, positive = stable)")
    ax.set_title("Minimum stability margin per bag, worst first", fontsize=11)
    ax.grid(True, axis="x", color="0.85", linewidth=0.6)
    fig.savefig(path)
    return path


def _plot_levels(rows: list[dict[str, Any]], path: Path) -> Path:
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    from rover_stability.model.margins import LEVEL_NAMES
    from rover_stability.tools.report import LEVEL_COLOURS

    n = len(rows)
    fig = Figure(figsize=(9, 1.8 + 0.28 * n), dpi=110, layout="constrained")
    ax = fig.subplots()
    y = np.arange(n)[::-1]
    left = np.zeros(n)
    for code, key in enumerate(("share_ok", "share_warn", "share_alarm", "share_unknown")):
        share = np.array([r[key] if r[key] is not None else 0.0 for r in rows])
        ax.barh(y, 100 * share, left=100 * left, color=LEVEL_COLOURS[code], edgecolor="none")
        left += share
    ax.set_yticks(y, [r["bag"] for r in rows], fontsize=8)
    ax.set_xlim(0, 100)
    ax.set_xlabel("share of the bag's time (%)")
    ax.set_title("Time at each level per bag", fontsize=11)
    fig.legend(handles=[Patch(color=LEVEL_COLOURS[c], label=LEVEL_NAMES[c]) for c in sorted(LEVEL_COLOURS)],
               loc="outside lower center", ncols=4, fontsize=9, frameon=False)
    fig.savefig(path)
    return path


def make_fleet_report(outdir: Path | str, out: Path | str | None = None, *, bag_reports: bool = True) -> FleetReport:
    """The fleet report of an evaluate OUTDIR (see the module docstring). ValueError when
    OUTDIR has no readable fleet.csv."""
    from rover_stability.tools.report import make_report

    outdir = Path(outdir)
    if not (outdir / FLEET_CSV).is_file():
        raise ValueError(f"{outdir}: no {FLEET_CSV} (not a fleet OUTDIR of rover-stability evaluate)")
    target = Path(out) if out is not None else outdir
    target.mkdir(parents=True, exist_ok=True)
    rows = worst_first(read_fleet_csv(outdir / FLEET_CSV))
    report = FleetReport(out=target, rows=rows)
    for r in rows:
        r["report"] = r["summary"] = ""
        bag_dir = outdir / r["bag"]
        if bag_reports and not r["error"] and bag_dir.is_dir():
            bag_out = bag_dir / BAG_REPORT_DIR
            make_report([bag_dir], bag_out, [r["bag"]])
            report.bag_reports[r["bag"]] = bag_out
            r["report"] = _rel(bag_out / hp.REPORT_HTML, target)
            r["summary"] = _rel(bag_out / "summary.md", target)
            r["summary_label"] = "summary"
    report.figures["min_margin"] = _plot_min_margin(rows, target / FLEET_FIGURES["min_margin"])
    report.figures["levels"] = _plot_levels(rows, target / FLEET_FIGURES["levels"])
    for r in rows:
        r["failed"] = "failed" if r["error"] else ""
        r.setdefault("summary_label", "")
    cols = [hp.Column("bag", "bag", text=True, link="report"), hp.Column("summary_label", "summary", text=True,
                                                                         link="summary"),
            hp.Column("duration", "duration (s)", fmt="{:.6g}"), hp.Column("cycles", "cycles"),
            hp.Column("share_ok", "OK share", fmt="{:.3f}"), hp.Column("share_warn", "WARN share", fmt="{:.3f}"),
            hp.Column("share_alarm", "ALARM share", fmt="{:.3f}"),
            hp.Column("share_unknown", "UNKNOWN share", fmt="{:.3f}"),
            hp.Column("first_warn", "first WARN (s)"), hp.Column("first_alarm", "first ALARM (s)"),
            hp.Column("min_margin", "min margin (N·m)", fmt="{:.4g}"),
            hp.Column("min_margin_edge", "edge", text=True), hp.Column("min_margin_time", "at t (s)"),
            hp.Column("liftoff", "lift-off (s)", text=True), hp.Column("tipping_samples", "tipping samples"),
            hp.Column("error", "error", text=True)]
    failed = sum(1 for r in rows if r["error"])
    cycles = sum(int(r["cycles"] or 0) for r in rows)
    sections = [
        (f"<p>{len(rows)} bags, {cycles} cycles, {failed} failed. Worst first (failed, then by minimum "
         "margin); click a column header to sort. A bag's name opens its report. Shares: of the bag's "
         "time at each level; times in s from the bag's first stamp; tipping samples: known cycles whose "
         f'minimum margin is at or below 0. Source: <a href="{hp.esc(_rel(outdir / FLEET_CSV, target))}">'
         f"{FLEET_CSV}</a>.</p>"),
        hp.sortable_table(cols, rows, table_id="fleet", row_class="failed"),
        "<h2>Fleet figures</h2>",
        hp.figure(report.figures["min_margin"], "minimum margin per bag (N·m), worst first"),
        hp.figure(report.figures["levels"], "share of time at each level per bag"),
    ]
    hp.write_page(report.html, f"Fleet stability report: {outdir.name}", sections)
    return report


def _rel(path: Path, start: Path) -> str:
    import os

    return Path(os.path.relpath(path.resolve(), start.resolve())).as_posix()
