"""Regenerate docs/criteria_comparison.md: when the thesis margin and the peer criteria
(rover_stability.criteria.peer_criteria) warn and reach zero, and the time-to-tip's lead, against the actual
loss of contact, over the 30 thesis scenarios in the physical convention.

    PYTHONPATH=. .venv/bin/python tools/criteria_table.py > docs/criteria_comparison.md

Options: --rate HZ (default 10), --window S, --warn-time S, --order 1|2 (time to tip).
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field

import numpy as np

from rover_stability.criteria.peer_criteria import (
    TimeToTip,
    TimeToTipConfig,
    criteria,
    energy_margin_threshold,
    force_angle_threshold,
    support_from_hint,
    warn_early,
)
from rover_stability.model.margins import LevelConfig
from rover_stability.model.rover_model import ModelInput, RoverModel
from rover_stability.model.rover_parameters import load_params
from rover_stability.scenarios.thesis_scenarios import generate, list_scenarios

P = load_params()
WHEELS = ("RF", "RR", "LF", "LR")
#: margin-like criteria in table order: key, label, unit
CRITERIA = (("thesis", "thesis", "m"), ("ssm", "SSM", "m"), ("nesm", "NESM", "m"), ("dsm", "DSM", "m"),
            ("fasm", "FASM", "N"))
#: time-to-tip predictors: key, label
TTT = (("ttt_thesis", "TtT(thesis)"), ("ttt_dsm", "TtT(DSM)"))
#: seconds before a loss onset at which the time-to-tip prediction is reported
PREDICTION_POINTS = (10.0, 5.0, 2.0, 1.0)
ZERO_TOL = 1e-9   # m; FASM: times the weight (N)


def conf0_geometry() -> tuple[float, float]:
    """Conf_0 at rest on flat ground: height (m) of its centre of mass above the contact plane and
    the horizontal distance (m) of the centre of mass to the front edge."""
    q = np.zeros((1, 12))
    q[0, 4:8] = np.radians([45, -45, -45, 45])
    z4, z3 = np.zeros((1, 4)), np.zeros((1, 3))
    out = RoverModel(P).evaluate(ModelInput(q, np.zeros((1, 12)), np.zeros((1, 12)), z4, z4, z4,
                                            np.zeros((1, 4), np.uint8), attitude=z3, angular_velocity=z3,
                                            angular_acceleration=z3, linear_acceleration=z3))
    return (float(out.centre_of_mass[0, 2] - out.contact_points[0, :, 2].mean()),
            float(out.contact_points[0, 0, 0] - out.centre_of_mass[0, 0]))


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index intervals [i0, i1] (inclusive) where mask holds."""
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if not m and start is not None:
            out.append((start, i - 1))
            start = None
    if start is not None:
        out.append((start, len(mask) - 1))
    return out


def lead(mask: np.ndarray, t: np.ndarray, lo: int, i0: int, i1: int) -> float | None:
    """Lead (s) of a flag over the loss onset at sample i0 (loss interval [i0, i1], search back to lo).

    The flag raised at the onset: the start of its run containing i0 (not before lo) -> t[i0] - t[start]
    >= 0. Not raised at the onset but later in the interval: the (negative) delay. Otherwise None.
    """
    if mask[i0]:
        j = i0
        while j > lo and mask[j - 1]:
            j -= 1
        return float(t[i0] - t[j])
    later = np.flatnonzero(mask[i0:i1 + 1])
    return float(t[i0] - t[i0 + later[0]]) if len(later) else None


def tip_edge(lost: np.ndarray) -> str:
    """Name the tip-over from the wheels that lost contact (physical RF, RR, LF, LR)."""
    names = {(1, 0, 1, 0): "rear edge (front lifted)", (0, 1, 0, 1): "front edge (rear lifted)",
             (0, 0, 1, 1): "right edge (left lifted)", (1, 1, 0, 0): "left edge (right lifted)"}
    key = tuple(int(x) for x in lost)
    return names.get(key, "+".join(w for w, x in zip(WHEELS, lost) if x) + " lifted")


@dataclass
class Event:
    scenario: str
    vv: float
    onset: float
    end: float
    tip: str
    warn_lead: dict = field(default_factory=dict)
    zero_lead: dict = field(default_factory=dict)
    at_onset: dict = field(default_factory=dict)
    predicted: dict = field(default_factory=dict)


def fmt(x: float | None, spec: str = ".1f") -> str:
    return "missed" if x is None else format(x, spec)


def fmt_pred(x: float | None) -> str:
    if x is None:
        return "—"
    return "∞" if np.isinf(x) else f"{x:.1f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--window", type=float, default=TimeToTipConfig.window)
    ap.add_argument("--warn-time", type=float, default=TimeToTipConfig.warn_time)
    ap.add_argument("--order", type=int, default=TimeToTipConfig.order)
    args = ap.parse_args(argv)
    rate = args.rate
    ttc = TimeToTipConfig(window=args.window, warn_time=args.warn_time, order=args.order)
    ttc.validate()
    warn = LevelConfig().warn
    h0, half_length = conf0_geometry()
    thr = {"thesis": warn, "ssm": warn, "dsm": warn, "nesm": energy_margin_threshold(warn, h0),
           "fasm": force_angle_threshold(warn, P.weight, h0)}
    ztol = {k: ZERO_TOL * (P.weight if k == "fasm" else 1.0) for k in thr}
    model = RoverModel(P, "physical")
    events: list[Event] = []
    quiet: list[tuple[str, float, dict, dict]] = []
    store: list[tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[int, int]]]] = []
    extra: dict[str, dict] = {}
    for spec in list_scenarios():
        s = generate(spec, P, rate)
        out = model.evaluate(s.model_input())
        expected = support_from_hint(s.contact_hint)
        cr = criteria(out, expected)
        series = {"thesis": out.margin_min_per_weight, "ssm": cr.static_margin_min,
                  "nesm": cr.energy_margin_min, "dsm": cr.dynamic_margin_min, "fasm": cr.force_angle_min}
        extra[spec.name] = {"ssm_min": float(np.min(cr.static_margin_min)),
                            # where all expected wheels carry load (not tipping: the thesis margin
                            # stops at 0 there, DSM goes on)
                            "dsm_vs_thesis": float(np.max(np.abs(cr.dynamic_margin - out.margin_per_weight)[
                                (out.normal_force > 0).all(axis=1)], initial=0.0)),
                            "surface": spec.surface}
        warn_mask = {k: series[k] <= thr[k] for k in series}
        zero_mask = {k: series[k] <= ztol[k] for k in series}
        ttt = {"ttt_thesis": TimeToTip(ttc).run(s.t, out.margin_min_per_weight),
               "ttt_dsm": TimeToTip(ttc).run(s.t, cr.dynamic_margin_min)}
        for k, v in ttt.items():
            warn_mask[k] = warn_early(v, ttc.warn_time)
        lost = expected & (out.normal_force <= 0.0)
        loss_runs = runs(lost.any(axis=1))
        store.append((s.t, out.margin_min_per_weight, cr.dynamic_margin_min, loss_runs))
        if not loss_runs:
            mins = {k: float(np.min(v)) for k, v in series.items()}
            first = {k: (float(s.t[np.argmax(m)]) if m.any() else None) for k, m in warn_mask.items()}
            first.update({"zero_" + k: (float(s.t[np.argmax(m)]) if m.any() else None) for k, m in zero_mask.items()})
            quiet.append((spec.name, spec.vv, mins, first))
            continue
        prev_end = 0
        for (i0, i1) in loss_runs:
            e = Event(spec.name, spec.vv, float(s.t[i0]), float(s.t[i1]), tip_edge(lost[i0]))
            for k in warn_mask:
                e.warn_lead[k] = lead(warn_mask[k], s.t, prev_end, i0, i1)
            for k in series:
                e.zero_lead[k] = lead(zero_mask[k], s.t, prev_end, i0, i1)
                e.at_onset[k] = float(series[k][i0])
            for k in ttt:
                e.predicted[k] = {}
                for before in PREDICTION_POINTS:
                    j = i0 - int(round(before * rate))
                    e.predicted[k][before] = float(ttt[k][j]) if j >= prev_end else None
            events.append(e)
            prev_end = i1 + 1

    ckeys = [k for k, _, _ in CRITERIA]
    clabels = [lab for _, lab, _ in CRITERIA]
    tkeys = [k for k, _ in TTT]
    tlabels = [lab for _, lab in TTT]
    w = sys.stdout.write
    w("# Peer stability criteria against the thesis margin and the actual loss of contact\n\n")
    w(f"Generated by `tools/criteria_table.py` ({rate:g} Hz, `physical` convention, all 30 thesis scenarios, "
      "`rover_stability.criteria.peer_criteria`); do not edit by hand. Formulas and references: the docstring of "
      "`rover_stability/criteria.py`.\n\n")
    w("## Method\n\n")
    w("* **Loss of contact**: the first sample of each interval in which a wheel expected in contact "
      "(contact hint not 'no contact') carries a normal force of 0 (the model's physical solver). "
      "The peer criteria's support polygon is that of the expected wheels (`support_from_hint`), not of "
      "the loaded ones, so the geometric criteria do not learn of a lift-off from the model's force solution.\n")
    w(f"* **Warn**: the criterion's minimum over the edges at or below its threshold. Thesis margin per "
      f"weight, SSM and DSM (horizontal-distance-like, m): `LevelConfig().warn` = {warn:g} m. The other two "
      f"are converted to the same static situation, a rover at rest whose centre of mass stands h0 = {h0:.4f} m "
      f"(Conf_0's height above its contact plane) above a level edge and {warn:g} m inside it: "
      f"NESM (a height of rise) sqrt(warn² + h0²) − h0 = {thr['nesm']:.5f} m (`energy_margin_threshold`); "
      f"FASM (N) W·atan(warn/h0) = {P.weight:.2f}·{np.arctan2(warn, h0):.4f} rad = {thr['fasm']:.3f} N "
      "(`force_angle_threshold`).\n")
    w(f"* **Zero**: the minimum at or below {ZERO_TOL:g} m ({ZERO_TOL:g}·W N for FASM).\n")
    w(f"* **Time to tip** (`TimeToTip`: order-{ttc.order} least-squares fit over a {ttc.window:g} s window, at "
      f"least {ttc.min_samples} samples, horizon {ttc.horizon:g} s) on the thesis margin_min per weight "
      f"(TtT(thesis)) and on the DSM minimum (TtT(DSM)); it warns when the prediction is below "
      f"{ttc.warn_time:g} s (`warn_early`).\n")
    w("* **Lead** (s) of a flag over a loss onset: onset − the start of the flag's run that contains the "
      "onset sample (searched back to the end of the previous loss interval, or t = 0). A flag raised only "
      "after the onset but within the loss interval gives the negative delay; *missed*: not raised at all "
      "before the interval ends. A loss at t = 0 (the rover cannot stand the commanded acceleration or "
      "configuration from the first sample) gives 0 for every flag raised at all.\n\n")

    w("## Loss-of-contact events: lead (s), warn / zero\n\n")
    w("| Scenario | a (m/s²) | Loss onset (s) | Interval end (s) | Tip | " + " | ".join(clabels)
      + " | " + " | ".join(f"{lab} warn" for lab in tlabels) + " |\n")
    w("|---|---|---|---|---|" + "---|" * (len(clabels) + len(tlabels)) + "\n")
    for e in events:
        cells = [f"{fmt(e.warn_lead[k])} / {fmt(e.zero_lead[k])}" for k in ckeys] + [fmt(e.warn_lead[k]) for k in tkeys]
        w(f"| {e.scenario} | {e.vv:g} | {e.onset:g} | {e.end:g} | {e.tip} | " + " | ".join(cells) + " |\n")

    w("\n## The criteria's minima at the loss onset\n\n")
    w("| Scenario | Loss onset (s) | " + " | ".join(f"{lab} ({u})" for _, lab, u in CRITERIA) + " |\n")
    w("|---|---|" + "---|" * len(CRITERIA) + "\n")
    for e in events:
        w(f"| {e.scenario} | {e.onset:g} | " + " | ".join(f"{e.at_onset[k]:.4f}" for k in ckeys) + " |\n")

    later = [e for e in events if e.onset > 0]
    w("\n## Time-to-tip predictions (s) before the later loss onsets: predicted / actual remaining time\n\n")
    w("| Scenario | Loss onset (s) | " + " | ".join(f"{lab} at −{b:g} s" for _, lab in TTT for b in PREDICTION_POINTS)
      + " |\n")
    w("|---|---|" + "---|" * (len(TTT) * len(PREDICTION_POINTS)) + "\n")
    for e in later:
        w(f"| {e.scenario} | {e.onset:g} | "
          + " | ".join(f"{fmt_pred(e.predicted[k][b])} / {b:g}" if e.predicted[k][b] is not None else "—"
                       for k in tkeys for b in PREDICTION_POINTS) + " |\n")

    w("\n## Scenarios without a loss of contact: minimum over the run and first warning (s)\n\n")
    w("| Scenario | a (m/s²) | " + " | ".join(f"{lab} min ({u})" for _, lab, u in CRITERIA) + " | "
      + " | ".join(f"{lab} first warn / zero" for lab in clabels) + " | "
      + " | ".join(f"{lab} first warn" for lab in tlabels) + " |\n")
    w("|---|---|" + "---|" * (len(CRITERIA) + len(clabels) + len(tlabels)) + "\n")

    def ft(x: float | None) -> str:
        return "—" if x is None else f"{x:g}"

    for name, vv, mins, first in quiet:
        w(f"| {name} | {vv:g} | " + " | ".join(f"{mins[k]:.4f}" for k in ckeys) + " | "
          + " | ".join(f"{ft(first[k])} / {ft(first['zero_' + k])}" for k in ckeys) + " | "
          + " | ".join(ft(first[k]) for k in tkeys) + " |\n")

    w(f"\n## Time-to-tip sensitivity (warn below {ttc.warn_time:g} s unless stated)\n\n")
    w("Median warn lead over the later loss onsets, onsets not warned at (late or missed), and the number "
      "of runs without a loss in which it warned at all.\n\n")
    w("| Driving margin | Order | Window (s) | Warn time (s) | Median lead (s) | Not warned at onset | Runs without loss warned |\n")
    w("|---|---|---|---|---|---|---|\n")
    for order in (1, 2):
        for window in (1.0, 2.0, 5.0):
            for wt in (ttc.warn_time, 2 * ttc.warn_time):
                cfg = TimeToTipConfig(
                    window=window, order=order, warn_time=wt, min_samples=ttc.min_samples, horizon=ttc.horizon
                )
                for label, col in (("thesis", 1), ("DSM", 2)):
                    leads, notw, quiet_warn = [], 0, 0
                    for item in store:
                        t_, series_, loss_ = item[0], item[col], item[3]
                        flag = warn_early(TimeToTip(cfg).run(t_, series_), wt)
                        if not loss_:
                            quiet_warn += int(flag.any())
                            continue
                        prev = 0
                        for i0, i1 in loss_:
                            x = lead(flag, t_, prev, i0, i1)
                            if x is None or x < 0:
                                notw += 1
                            elif t_[i0] > 0:
                                leads.append(x)
                            prev = i1 + 1
                    w(f"| {label} | {order} | {window:g} | {wt:g} | {np.median(leads):.1f} | {notw} | {quiet_warn} |\n")

    # headline numbers, computed
    w("\n## Summary (computed)\n\n")
    w(
        f"{len(events)} loss-of-contact events in {len({e.scenario for e in events})} scenarios; "
        f"{len(events) - len(later)} start at t = 0, so lead times are informative for the {len(later)} later "
        "onsets.\n\n"
    )
    w(
        "| Flag | warned at the onset | median warn lead, later onsets (s) | warned late | missed | at zero at the onset | zero late | zero never |\n"
    )
    w("|---|---|---|---|---|---|---|---|\n")
    for k, lab in [(k, lab) for k, lab, _ in CRITERIA] + list(TTT):
        wl = [e.warn_lead[k] for e in events]
        leads = [e.warn_lead[k] for e in later if e.warn_lead[k] is not None and e.warn_lead[k] >= 0]
        on = sum(1 for x in wl if x is not None and x >= 0)
        late = sum(1 for x in wl if x is not None and x < 0)
        miss = sum(1 for x in wl if x is None)
        if k in e.zero_lead:
            zl = [e.zero_lead[k] for e in events]
            zon = str(sum(1 for x in zl if x is not None and x >= 0))
            zlate = str(sum(1 for x in zl if x is not None and x < 0))
            znever = str(sum(1 for x in zl if x is None))
        else:
            zon = zlate = znever = "—"
        med = f"{np.median(leads):.1f}" if leads else "—"
        w(f"| {lab} | {on} | {med} | {late} | {miss} | {zon} | {zlate} | {znever} |\n")
    ssm_miss = [e for e in events if e.warn_lead["ssm"] is None or e.warn_lead["ssm"] < 0]
    if ssm_miss:
        w(
            "\nSSM did not warn at the onset (late or missed) in: "
            + ", ".join(f"{e.scenario} @ {e.onset:g} s (SSM {e.at_onset['ssm']:.3f} m)" for e in ssm_miss)
            + ".\n"
        )
    findings(w, events, quiet, extra, ttc, h0, half_length)
    return 0


def warn_m() -> float:
    return LevelConfig().warn


def findings(
    w, events: list[Event], quiet: list, extra: dict, ttc: TimeToTipConfig, h0: float, half_length: float
) -> None:
    """The headline findings, with the numbers looked up in this run's results."""

    def ev(name: str, onset: float | None = None) -> Event:
        return next(e for e in events if e.scenario == name and (onset is None or abs(e.onset - onset) < 0.05))

    def q(name: str) -> tuple:
        return next(x for x in quiet if x[0] == name)

    w("\n## Findings\n\n")
    try:
        c4, c3, c1 = ev("case04_test3"), ev("case03_test3"), ev("case01_test3")
        c7 = ev("case07_test3")
        w(
            f"1. **The static margin misses acceleration-driven tips.** In case 4 test 3 (Example 1, 5 m/s²) the "
            f"physical rover's front wheels lift from {c4.onset:g} s: the forward acceleration's d'Alembert load "
            "acts at the centre of mass above the ground and tips the rover backwards about its rear edge, while "
            f"the centre of mass's vertical projection stays {c4.at_onset['ssm']:.3f} m inside the polygon (SSM "
            f"never below {extra['case04_test3']['ssm_min']:.3f} m in the run). Case 1 test 3 (Conf_0, 5 m/s²) "
            f"tips from the first sample with SSM {c1.at_onset['ssm']:.3f} m; case 3 test 3 from {c3.onset:g} s with "
            f"SSM {c3.at_onset['ssm']:.3f} m. The same holds for every flat-ground acceleration case, the incline "
            "climbs of case 7 (there SSM reaches zero only "
            f"{-c7.zero_lead['ssm']:.1f} s after the front has lifted, when the closing shoulders move the centre "
            "of mass over the rear edge) and the sinusoid runs of case 9. NESM is as geometric as SSM (it is zero "
            "exactly where SSM is) and misses the same events. The thesis margin, DSM and FASM include the "
            f"inertial load: they warn {c4.warn_lead['thesis']:.1f} / {c4.warn_lead['dsm']:.1f} / "
            f"{c4.warn_lead['fasm']:.1f} s before the loss in case 4 test 3 and are at zero at the onset.\n"
        )
    except StopIteration:
        pass
    lvl = [n for n, x in extra.items() if x["surface"] == "flat" and n.split("_")[0] in ("case01", "case03", "case04")]
    if lvl:
        d = max(extra[n]["dsm_vs_thesis"] for n in lvl)
        w(
            f"2. **DSM is the thesis margin on a level four-wheel support.** Over cases 1, 3 and 4 (flat, "
            f"symmetric, level) |DSM − thesis margin/W| ≤ {d:.1e} m on every edge and sample: both are the "
            "moment of the applied load (weights + inertial forces and torques) about the edge, i.e. the moment "
            "the lifting wheels' normal forces supply. They part where the thesis uses its fixed lateral and "
            "longitudinal axes instead of the edge lines (inclined or non-parallel edges), and on three-wheel "
            "supports; past the tip DSM goes negative while the thesis margin, built from the model's normal "
            "forces, stays near 0. FASM has the sign "
            "of DSM by construction (its effective force has the load's moment about each axis), so it reaches "
            "zero at the same samples. Near zero sin θ = (moment about the axis)/(|f*|·|l|), so β ≈ W·DSM/|l|: "
            "a fixed β threshold is a DSM threshold proportional to the distance |l| of the centre of mass from "
            f"the axis. The conversion matched an edge at |l| = sqrt(warn² + h0²) = {np.hypot(warn_m(), h0):.3f} m; "
            f"Conf_0's front and rear edges lie at {np.hypot(half_length, h0):.3f} m, so there FASM warns as if "
            f"the DSM threshold were {np.hypot(half_length, h0) / np.hypot(warn_m(), h0):.1f} times larger (the "
            "earlier FASM warnings in the table).\n"
        )
    try:
        n5, n6 = q("case05_test1"), q("case06_test3")
        w(
            f"3. **Three-wheel support (cases 5-6, the physical LR wheel lifted).** The peer criteria use the "
            "triangle of the three supporting wheels, whose diagonal replaces the two edges of the lifted wheel; "
            f"in case 5 test 1 that diagonal passes {n5[2]['ssm']:.3f} m from the centre of mass (SSM = DSM, "
            f"warning from t = 0) while the thesis margin, evaluated on its fixed wheel pairs, stays at "
            f"{n5[2]['thesis']:.4f} m and never warns. In case 6 test 3 (the step run in which the physical left "
            f"shoulders close to Conf_8 and the roll grows) SSM and DSM go negative from {n6[3]['zero_ssm']:g} s: "
            f"the centre of mass passes {-n6[2]['ssm'] * 1000:.0f} mm outside the right edge, whose wheels stand "
            "on the step's slope, while "
            f"the model keeps all three wheels loaded (thesis margin ≥ {n6[2]['thesis']:.4f} m). Nothing but the "
            "ground forces of the right wheels (which have no moment about their own edge line) and of the left "
            "front wheel (which can only push up, tipping further) can balance the load about that line, so the "
            "rover must tip there unless friction at the left front wheel holds it; the model's frictionless "
            "support-plane balance (three equations in the mean-normal frame, exact only for coplanar contacts "
            "with a common normal) does not see it.\n"
        )
    except StopIteration:
        pass
    try:
        e10 = ev("case10_test3", 177.9)
        w(
            f"4. **The converse on the random surface.** In case 10 test 3 at {e10.onset:g} s the model lifts the "
            f"rear wheels for {e10.end - e10.onset + 0.1:.1f} s while DSM stays at {e10.at_onset['dsm']:.3f} m: "
            "the contacts there are far from coplanar (front and rear wheels 0.3 m apart in height at 48° pitch "
            "while the listing's surface normals stay vertical), and the horizontal inertial load is reacted "
            "at a different height in the model's balance than about the real edge line. Where the contact "
            "points are coplanar the two agree to round-off (test_criteria checks it on flat ground).\n"
        )
    except StopIteration:
        pass
    later = [e for e in events if e.onset > 0]
    lin = [e.warn_lead["ttt_thesis"] for e in later if e.warn_lead["ttt_thesis"] is not None]
    thr_ = [e.warn_lead["thesis"] for e in later if e.warn_lead["thesis"] is not None]
    try:
        c4 = ev("case04_test3")
        w(
            f"5. **Time to tip.** With the default order-{ttc.order}, {ttc.window:g} s fit, the prediction is "
            f"accurate where the margin falls steadily (case 4 test 3: {fmt_pred(c4.predicted['ttt_thesis'][5.0])} s "
            f"predicted 5 s before the loss, {fmt_pred(c4.predicted['ttt_thesis'][2.0])} s at 2 s before) but lags "
            "where the fall accelerates (case 9 test 3: no crossing predicted 2 s before): a linear fit "
            "extrapolates the window's mean slope. Its WARN-early rule (below "
            f"{ttc.warn_time:g} s) fires a median {np.median(lin):.1f} s before the loss against "
            f"{np.median(thr_):.1f} s for the thesis margin's own {LevelConfig().warn:g} m threshold: in these "
            "slow scenarios the static threshold already gives more warning, and the time to tip adds lead only "
            "where the margin crosses the threshold late (case 8 test 2). A quadratic fit over the same window "
            "(order 2, see the sensitivity table) predicts the smooth scenarios almost exactly and warns a full "
            f"{ttc.warn_time:g} s ahead with no more warnings in loss-free runs; these margins are noise-free, "
            "so the default stays linear until it has been checked on measured (noisy) data.\n"
        )
    except StopIteration:
        pass


if __name__ == "__main__":
    raise SystemExit(main())
