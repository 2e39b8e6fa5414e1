"""Offline configuration advice over a recording: ``rover-stability advise BAG --out DIR``.

The bag runs through evaluate's pipeline (tools/evaluate.run_bag: the node's configuration, the
batch path), then the configuration advisor (advisor/configuration_advisor.py) advises on every
known cycle (every `stride`-th with --stride) with the request's joints, step and acceleration.
DIR/advice.csv, one row per advised cycle, columns (docs/CONTRACT.md, exactly)::

    t, status, differential_r, differential_l, conjunctional_r, conjunctional_l, shoulder_rf,
    shoulder_rr, shoulder_lf, shoulder_lr, roll, pitch, support, margin_min_per_weight,
    advised_margin_min_per_weight, gain

t s from the bag's first stamp (the evaluate CSV's t); status IMPROVED / ALREADY_BEST /
INFEASIBLE / UNKNOWN; the recommended joints (rad); roll, pitch the predicted attitude (rad,
REP 103); support the current support ("rf+rr+lf+lr"), margin_min_per_weight the current margin
(m), advised_margin_min_per_weight the model's margin at the recommended configuration (m),
gain their difference (m). UNKNOWN rows: every numeric cell and support empty. Floats in repr
precision. No DDS.
"""
from __future__ import annotations

import csv
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rover_stability.advisor.configuration_advisor import (
    DEFAULT_MAX_STEP,
    MAX_ITERATIONS,
    AdviceRequest,
    AdviceStatus,
    ConfigurationAdvisor,
)
from rover_stability.advisor.sensitivity import RECONFIGURABLE_JOINTS
from rover_stability.bag.bag_io import BagError
from rover_stability.model.margins import UNKNOWN
from rover_stability.model.rover_model import RoverModel

__all__ = ["ADVICE_COLUMNS", "ADVICE_CSV", "DEFAULT_MAX_STEP", "RECONFIGURABLE_JOINTS", "AdviceRequest", "AdviceRun",
           "BagError", "advise_bag", "advise_many", "advise_to", "first_zero", "read_advice_csv", "scenario_table",
           "write_advice_csv"]

#: The file in DIR.
ADVICE_CSV = "advice.csv"
#: Its columns, exactly and in this order (docs/CONTRACT.md).
ADVICE_COLUMNS: tuple[str, ...] = (("t", "status") + RECONFIGURABLE_JOINTS
                                   + ("roll", "pitch", "support", "margin_min_per_weight",
                                      "advised_margin_min_per_weight", "gain"))
#: The numeric columns (empty cells on UNKNOWN rows).
NUMERIC_COLUMNS: tuple[str, ...] = RECONFIGURABLE_JOINTS + ("roll", "pitch", "margin_min_per_weight",
                                                            "advised_margin_min_per_weight", "gain")


@dataclass
class AdviceRun:
    """The advice over one bag: t (n,) s, status (n,) names, joints (n, 8) rad, roll, pitch (n,)
    rad, support (n,) texts, margin, advised, gain (n,) m (NaN on UNKNOWN rows), the wall time
    of the advice (s) and of the evaluation before it (s)."""

    bag: Path
    t: np.ndarray
    status: list[str]
    joints: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    support: list[str]
    margin: np.ndarray
    advised: np.ndarray
    gain: np.ndarray
    elapsed: float
    evaluate_elapsed: float
    compute_times: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def columns(self) -> dict[str, Any]:
        """ADVICE_COLUMNS -> values (n,)."""
        cols: dict[str, Any] = {"t": self.t, "status": self.status}
        for j, name in enumerate(RECONFIGURABLE_JOINTS):
            cols[name] = self.joints[:, j]
        cols.update(roll=self.roll, pitch=self.pitch, support=self.support, margin_min_per_weight=self.margin,
                    advised_margin_min_per_weight=self.advised, gain=self.gain)
        return cols


def advise_bag(bag: Path, *, params_file: Path | None = None, overrides: Mapping[str, Any] | None = None,
               request: AdviceRequest | None = None, stride: int = 1,
               max_iterations: int = MAX_ITERATIONS) -> AdviceRun:
    """Evaluate `bag` (evaluate.run_bag) and advise on every stride-th cycle (see the module
    docstring). Raises bagio.BagError or ValueError like evaluate."""
    from rover_stability.tools.evaluate import run_bag

    if stride < 1:
        raise ValueError(f"stride must be at least 1, got {stride}")
    ev = run_bag(Path(bag), params_file=params_file, overrides=overrides)
    s = ev.settings
    model = RoverModel(s.rover, ev.convention, backend=s.pipeline.model_backend)
    advisor = ConfigurationAdvisor(model, contact_height_tolerance=s.pipeline.contact_height_tolerance,
                                   criterion=s.pipeline.criterion, max_iterations=max_iterations)
    req = request if request is not None else AdviceRequest()
    start = time.perf_counter()
    rows = range(0, len(ev.stamps_ns), stride)
    n = len(rows)
    nan = np.full(n, np.nan)
    t = (np.asarray(ev.stamps_ns, np.int64)[list(rows)] - ev.inputs.first_stamp_ns) / 1e9
    run = AdviceRun(bag=Path(bag), t=t, status=[], joints=np.full((n, 8), np.nan), roll=nan.copy(),
                    pitch=nan.copy(), support=[], margin=nan.copy(), advised=nan.copy(), gain=nan.copy(),
                    elapsed=0.0, evaluate_elapsed=ev.decode_elapsed + ev.elapsed, compute_times=nan.copy())
    cycles = ev.cycles
    for k, i in enumerate(rows):
        c = cycles[i]
        if c.level == UNKNOWN or c.output is None or c.model_input is None:
            run.status.append(AdviceStatus.UNKNOWN)
            run.support.append("")
            continue
        advice = advisor.advise(c.model_input, req, lifted_wheels=c.lifted_wheels, output=c.output)
        run.status.append(str(advice.status))
        run.compute_times[k] = advice.elapsed
        rec, cur = advice.recommended, advice.current
        if rec is None or cur is None:
            run.support.append("")
            continue
        run.joints[k] = rec.joint_position
        run.roll[k], run.pitch[k] = rec.attitude[0], rec.attitude[1]
        run.support.append(cur.support)
        run.margin[k], run.advised[k] = cur.margin_min_per_weight, rec.margin_min_per_weight
        run.gain[k] = advice.gain
    run.elapsed = time.perf_counter() - start
    return run


def _cell(v: Any) -> str:
    if isinstance(v, str):
        return v
    f = float(v)
    return "" if math.isnan(f) else repr(f)


def write_advice_csv(run: AdviceRun, path: Path) -> Path:
    """`run` as ADVICE_COLUMNS (module docstring); returns the path."""
    cols = run.columns()
    with Path(path).open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(ADVICE_COLUMNS)
        for i in range(len(run)):
            row = []
            for name in ADVICE_COLUMNS:
                v = cols[name][i]
                if name != "t" and run.status[i] == AdviceStatus.UNKNOWN and name != "status":
                    row.append("")
                else:
                    row.append(_cell(v))
            w.writerow(row)
    return Path(path)


def read_advice_csv(path: Path) -> dict[str, np.ndarray]:
    """An advice.csv back as columns: floats (NaN for empty cells), status and support as str arrays."""
    with Path(path).open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows or tuple(rows[0]) != ADVICE_COLUMNS:
        raise ValueError(f"{path}: not an advice.csv (columns {ADVICE_COLUMNS})")
    body = rows[1:]
    out: dict[str, np.ndarray] = {}
    for k, name in enumerate(ADVICE_COLUMNS):
        values = [r[k] for r in body]
        if name in ("status", "support"):
            out[name] = np.array(values, dtype=str)
        else:
            out[name] = np.array([float(v) if v else math.nan for v in values])
    return out


def advise_to(bag: Path, out: Path, **kwargs: Any) -> AdviceRun:
    """advise_bag into the directory `out` (created; may exist): out/advice.csv."""
    run = advise_bag(bag, **kwargs)
    Path(out).mkdir(parents=True, exist_ok=True)
    write_advice_csv(run, Path(out) / ADVICE_CSV)
    return run


def first_zero(t: np.ndarray, margin: np.ndarray) -> float:
    """The first t where the margin is at or below zero (NaN if never)."""
    hit = np.flatnonzero(np.asarray(margin) <= 0.0)
    return float(t[hit[0]]) if hit.size else math.nan


def scenario_table(run_dir: Path, index: Path | None = None) -> str:
    """The docs/advisor.md table of an advise run over bags (DIR/<bag>/advice.csv): per bag the
    advised cycles, how many improved, the minimum margin per weight along the run as recorded and
    with the advisor's configuration at each cycle, and the first time each reaches zero (the
    rover tips about an edge: a wheel lifts); `index` (bags/thesis/index.yaml) adds the example."""
    import yaml

    examples: dict[str, Any] = {}
    if index is not None:
        for b in yaml.safe_load(Path(index).read_text()).get("bags", []):
            examples[b["name"]] = b.get("example")
    lines = ["| bag | example | cycles advised | improved | min margin, recorded (m) | min margin, advised (m) "
             "| margin reaches 0: recorded (s) | advised (s) |", "|---|---|---|---|---|---|---|---|"]
    for folder in sorted(p for p in Path(run_dir).iterdir() if (p / ADVICE_CSV).is_file()):
        c = read_advice_csv(folder / ADVICE_CSV)
        known = c["status"] != AdviceStatus.UNKNOWN
        rec, adv = c["margin_min_per_weight"][known], c["advised_margin_min_per_weight"][known]
        t = c["t"][known]
        ex = examples.get(folder.name)

        def fmt(v: float, spec: str) -> str:
            return "never" if math.isnan(v) else format(v, spec)

        improved = int((c["status"] == AdviceStatus.IMPROVED).sum())
        lines.append(f"| {folder.name} | {'' if ex is None else ex} | {int(known.sum())} | {improved} | "
                     f"{np.nanmin(rec):.4f} | {np.nanmin(adv):.4f} | "
                     f"{fmt(first_zero(t, rec), '.1f')} | {fmt(first_zero(t, adv), '.1f')} |")
    return "\n".join(lines) + "\n"


def _advise_one(task: tuple[Path, Path, dict[str, Any]]) -> tuple[str, int, int, float, str]:
    """One bag of `advise_many` (a worker process): (bag, cycles, improved, seconds, error)."""
    bag, out, kwargs = task
    try:
        run = advise_to(bag, out, **kwargs)
    except (BagError, ValueError, OSError) as exc:
        return str(bag), 0, 0, 0.0, str(exc)
    return str(bag), len(run), sum(s == AdviceStatus.IMPROVED for s in run.status), run.elapsed, ""


def advise_many(bags: list[Path], out: Path, *, jobs: int = 1,
                **kwargs: Any) -> list[tuple[str, int, int, float, str]]:
    """advise_to for several bags into out/<bag name>/ on `jobs` worker processes (1: in this
    process), in the order given: per bag (bag, cycles advised, improved, seconds, error; "" when
    it succeeded)."""
    tasks = [(Path(b), Path(out) / Path(b).name.removesuffix(".mcap"), kwargs) for b in bags]
    if jobs <= 1:
        return [_advise_one(t) for t in tasks]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(_advise_one, tasks))
