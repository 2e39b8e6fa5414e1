"""Fleet evaluation: many bags, one task per bag, on local processes or a Dask cluster.

``rover-stability evaluate BAG [BAG ...] --out OUTDIR [--jobs N | --scheduler ADDRESS]``: every
bag (a BAG may also be a directory of bags) is evaluated like a single bag
(:func:`rover_stability.tools.evaluate.evaluate_bag`) into ``OUTDIR/<bag name>/`` (``outputs``
bag and ``outputs.csv``; ``--no-bag``: the CSV only), and ``OUTDIR/fleet.csv`` gets one row per
bag (:data:`FLEET_COLUMNS`). A bag that fails is a row with its error (and no directory); the
others go on. Two bags with the same name are refused before anything runs.

Where the work runs:

* ``--jobs N`` (default: the cores available to this process): N worker processes (spawned,
  not forked: the parent may hold numba's threads); each evaluates bags by path and writes its
  bag's directory (staged, renamed at the end, as evaluate does). numba's parallel kernel gets
  cores / N threads per worker, so N workers do not oversubscribe the cores.
* ``--scheduler ADDRESS``: the same task on a Dask distributed cluster. The workers need only
  this package: the client sends each bag's files (metadata.yaml and the .mcap files) with its
  task, the worker evaluates in a temporary directory and returns the output files and the row,
  and the client writes ``OUTDIR``. The files are the same as with ``--jobs``.

fleet.csv (one row per bag, in the order given; floats in repr precision, empty = none):
``bag`` (name), ``path``, ``duration`` (s, last minus first cycle stamp), ``cycles``,
``share_ok``, ``share_warn``, ``share_alarm``, ``share_unknown`` (fraction of the time at each
level; a row holds until the next row's t, the last one for the median step),
``first_warn``, ``first_alarm`` (s from the bag's first stamp), ``min_margin`` (N*m),
``min_margin_edge``, ``min_margin_time`` (s), ``liftoff`` (per wheel, the intervals of lost
contact, ``RF 1.5-2.0; LR 3.0-3.5`` in s), ``tipping_samples`` (known cycles whose minimum margin
is at or below zero: the universal moment reached a critical moment), ``error`` (empty on
success).
"""
from __future__ import annotations

import csv
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

FLEET_CSV = "fleet.csv"
FLEET_COLUMNS: tuple[str, ...] = (
    "bag", "path", "duration", "cycles", "share_ok", "share_warn", "share_alarm", "share_unknown",
    "first_warn", "first_alarm", "min_margin", "min_margin_edge", "min_margin_time", "liftoff",
    "tipping_samples", "error",
)


class FleetError(ValueError):
    """The fleet cannot be evaluated as asked (no bags, duplicate names, an existing output)."""


@dataclass(frozen=True)
class FleetOptions:
    """What each bag's evaluation gets: convention (None: the params file's), params_file,
    no_bag (CSV only), method (evaluate's: batch or cycle)."""

    convention: str | None = None
    params_file: Path | None = None
    no_bag: bool = False
    method: str = "batch"


@dataclass
class FleetResult:
    """rows: one dict per bag (FLEET_COLUMNS), in the order given; elapsed: wall time (s)."""

    out: Path
    rows: list[dict[str, Any]]
    elapsed: float
    workers: str = ""

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["error"]]

    @property
    def cycles(self) -> int:
        return sum(int(r["cycles"] or 0) for r in self.rows)


# --- the bags ----------------------------------------------------------------------------------
def _is_bag(path: Path) -> bool:
    return (path / "metadata.yaml").is_file()


def collect_bags(paths: Iterable[Path | str]) -> list[Path]:
    """The bag directories of `paths`: a bag directory (or an .mcap file in one) is itself, a
    directory of bags gives its bags (sorted by name, one level down). FleetError when a path
    is neither, or two bags share a name (their outputs would collide)."""
    bags: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.is_file() and p.suffix == ".mcap":
            p = p.parent
        if p.is_dir() and _is_bag(p):
            bags.append(p)
        elif p.is_dir():
            found = sorted(c for c in p.iterdir() if c.is_dir() and _is_bag(c))
            if not found:
                raise FleetError(f"{p}: neither a rosbag2 bag (no metadata.yaml) nor a directory of bags")
            bags.extend(found)
        else:
            raise FleetError(f"{p}: no such bag or directory")
    if not bags:
        raise FleetError("no bags given")
    names: dict[str, Path] = {}
    for b in bags:
        if b.name in names:
            raise FleetError(f"two bags are named {b.name!r} ({names[b.name]} and {b}); their outputs "
                             f"would both be OUTDIR/{b.name}")
        names[b.name] = b
    return bags


# --- one bag -----------------------------------------------------------------------------------
def _level_shares(t: np.ndarray, level: np.ndarray) -> dict[int, float]:
    from rover_stability.model.margins import LEVEL_NAMES

    if len(t) == 0:
        return {code: math.nan for code in LEVEL_NAMES}
    step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    held = np.diff(np.append(t, t[-1] + step))
    total = float(held.sum())
    return {code: float(held[level == code].sum()) / total if total > 0 else math.nan for code in LEVEL_NAMES}


def summary_row(table: Any, name: str, path: str) -> dict[str, Any]:
    """The fleet.csv row of a results table (results.table.ResultTable)."""
    from rover_stability.model.frames import WHEELS
    from rover_stability.model.margins import ALARM, OK, UNKNOWN, WARN
    from rover_stability.tools.report import summarize_run

    s = summarize_run(table, name)
    shares = _level_shares(table.t, table.level)
    tipping = getattr(table, "tipping", None)
    if tipping is not None:
        n_tip = int(np.count_nonzero(np.nan_to_num(np.asarray(tipping, float)) > 0))
    else:
        n_tip = int(np.count_nonzero(table.known & (np.nan_to_num(table.margin_min, nan=np.inf) <= 0.0)))
    liftoff = "; ".join(f"{w.upper()} " + ", ".join(f"{a!r}-{b!r}" for a, b in s.contact_loss[w])
                        for w in WHEELS if s.contact_loss.get(w))
    return {
        "bag": name, "path": path, "duration": (s.t_end - s.t_start) if s.rows else None,
        "cycles": s.rows, "share_ok": shares[OK], "share_warn": shares[WARN],
        "share_alarm": shares[ALARM], "share_unknown": shares[UNKNOWN],
        "first_warn": s.first_warn, "first_alarm": s.first_alarm, "min_margin": s.min_margin,
        "min_margin_edge": s.min_margin_edge or "", "min_margin_time": s.min_margin_time,
        "liftoff": liftoff, "tipping_samples": n_tip, "error": "",
    }


def error_row(name: str, path: str, error: str) -> dict[str, Any]:
    row: dict[str, Any] = {c: None for c in FLEET_COLUMNS}
    row.update(bag=name, path=path, error=error, liftoff="", min_margin_edge="")
    return row


def evaluate_one(bag: Path, out: Path, options: FleetOptions, source: str | None = None) -> dict[str, Any]:
    """Evaluate one bag into the new directory `out`; its fleet row (with the error instead,
    never raising on a bad bag). source: the bag's path as the client knows it (default: bag)."""
    from rover_stability.tools.evaluate import evaluate_bag

    bag = Path(bag)
    where = source or str(bag)
    try:
        ev, _counts = evaluate_bag(bag, out, convention=options.convention, params_file=options.params_file,
                                   no_bag=options.no_bag,
                                   source=where, method=options.method)
        return summary_row(ev.table(), bag.name, where)
    except Exception as exc:  # noqa: BLE001 - a failing bag is a row, the fleet goes on
        return error_row(bag.name, where, f"{type(exc).__name__}: {str(exc).replace(str(bag), where)}")


def _read_tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _write_tree(root: Path, files: dict[str, bytes]) -> None:
    for rel, data in files.items():
        target = root / rel
        if target.resolve().parent != root.resolve() and root.resolve() not in target.resolve().parents:
            raise FleetError(f"refusing to write {rel!r} outside {root}")
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)


def evaluate_files(name: str, bag_files: dict[str, bytes], options: FleetOptions, source: str
                   ) -> tuple[dict[str, Any], dict[str, bytes]]:
    """The Dask task: a bag given as its files (relative name -> bytes) evaluated in a
    temporary directory; (fleet row, output files: relative name -> bytes; empty on error)."""
    with tempfile.TemporaryDirectory(prefix="rover_stability_fleet_") as tmp:
        bag = Path(tmp) / "in" / name
        bag.mkdir(parents=True)
        _write_tree(bag, bag_files)
        out = Path(tmp) / "out" / name
        row = evaluate_one(bag, out, options, source)
        files = _read_tree(out) if not row["error"] else {}
    return row, files


# --- progress ----------------------------------------------------------------------------------
class Progress:
    """A one-line progress bar on a terminal (nothing otherwise): bags done, failed, elapsed."""

    def __init__(self, total: int, stream: Any = None, enabled: bool | None = None) -> None:
        self.total = total
        self.stream = sys.stderr if stream is None else stream
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)()) if enabled is None else enabled
        self.done = self.failed = 0
        self.start = time.perf_counter()

    def update(self, row: dict[str, Any]) -> None:
        self.done += 1
        self.failed += bool(row["error"])
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        failed = f", {self.failed} failed" if self.failed else ""
        self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} bags"
                          f"{failed}, {time.perf_counter() - self.start:.1f} s ({row['bag']})\x1b[K")
        if self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


# --- the fleet ---------------------------------------------------------------------------------
def available_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _init_worker(threads: int) -> None:
    os.environ["NUMBA_NUM_THREADS"] = str(threads)


def _run_processes(bags: list[Path], out: Path, options: FleetOptions, jobs: int,
                   done: Callable[[int, dict[str, Any]], None]) -> None:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    if jobs == 1:   # in this process: no start-up, the same results
        for i, bag in enumerate(bags):
            done(i, evaluate_one(bag, out / bag.name, options))
        return
    threads = max(1, available_cores() // jobs)
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                             initargs=(threads,)) as pool:
        pending = {pool.submit(evaluate_one, bag, out / bag.name, options): i for i, bag in enumerate(bags)}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                i = pending.pop(fut)
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - a worker died: that bag failed
                    row = error_row(bags[i].name, str(bags[i]), f"{type(exc).__name__}: {exc}")
                done(i, row)


def _run_dask(bags: list[Path], out: Path, options: FleetOptions, scheduler: str,
              done: Callable[[int, dict[str, Any]], None]) -> str:
    from distributed import Client, as_completed

    from rover_stability.bag.bag_io import StagedOutput

    with Client(scheduler, timeout="30s") as client:
        workers = client.scheduler_info().get("workers", {})
        futures = {}
        for i, bag in enumerate(bags):
            files = _read_tree(bag)
            fut = client.submit(evaluate_files, bag.name, files, options, str(bag), pure=False,
                                key=f"evaluate-{i}-{bag.name}")
            futures[fut] = i
        for fut in as_completed(list(futures)):
            i = futures[fut]
            bag = bags[i]
            try:
                row, files = fut.result()
                if not row["error"]:
                    with StagedOutput(out / bag.name) as staged:
                        staged.staging.mkdir()
                        _write_tree(staged.staging, files)
                        staged.commit()
            except Exception as exc:  # noqa: BLE001 - a lost task or a write error: that bag failed
                row = error_row(bag.name, str(bag), f"{type(exc).__name__}: {exc}")
            done(i, row)
    return f"dask {scheduler} ({len(workers)} workers)"


def evaluate_fleet(paths: Sequence[Path | str], out: Path | str, *, jobs: int | None = None,
                   scheduler: str | None = None, options: FleetOptions = FleetOptions(),
                   progress: Progress | None = None) -> FleetResult:
    """Evaluate the bags of `paths` into OUTDIR `out` (created if needed) and write
    OUTDIR/fleet.csv (see the module docstring). FleetError before anything runs when the bags
    cannot be collected or an output (OUTDIR/<bag>, OUTDIR/fleet.csv) exists already."""
    bags = collect_bags(paths)
    out = Path(out)
    for target in [out / FLEET_CSV] + [out / b.name for b in bags]:
        if target.exists():
            raise FleetError(f"{target}: exists already; remove it or choose another OUTDIR")
    if jobs is not None and jobs < 1:
        raise FleetError(f"--jobs must be at least 1, got {jobs}")
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any] | None] = [None] * len(bags)
    bar = progress if progress is not None else Progress(len(bags), enabled=False)

    def done(i: int, row: dict[str, Any]) -> None:
        rows[i] = row
        bar.update(row)

    start = time.perf_counter()
    if scheduler:
        workers = _run_dask(bags, out, options, scheduler, done)
    else:
        n = min(jobs or available_cores(), len(bags))
        _run_processes(bags, out, options, n, done)
        workers = f"{n} process{'es' if n > 1 else ''}"
    elapsed = time.perf_counter() - start
    final = [r if r is not None else error_row(b.name, str(b), "not evaluated") for r, b in zip(rows, bags)]
    write_fleet_csv(final, out / FLEET_CSV)
    return FleetResult(out=out, rows=final, elapsed=elapsed, workers=workers)


# --- fleet.csv ---------------------------------------------------------------------------------
def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def write_fleet_csv(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    tmp = path.with_name(f".{path.name}.partial")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(FLEET_COLUMNS)
        for row in rows:
            w.writerow([_cell(row.get(c)) for c in FLEET_COLUMNS])
    os.replace(tmp, path)
    return path


_INT_COLUMNS = ("cycles", "tipping_samples")
_TEXT_COLUMNS = ("bag", "path", "min_margin_edge", "liftoff", "error")


def read_fleet_csv(path: Path | str) -> list[dict[str, Any]]:
    """The rows of a fleet.csv (numbers as float/int, empty cells None)."""
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None or tuple(header[:len(FLEET_COLUMNS)]) != FLEET_COLUMNS:
            raise ValueError(f"{path}: not a fleet.csv (header {header})")
        rows = []
        for cells in reader:
            row: dict[str, Any] = {}
            for name, text in zip(header, cells):
                if name in _TEXT_COLUMNS:
                    row[name] = text
                elif text == "":
                    row[name] = None
                elif name in _INT_COLUMNS:
                    row[name] = int(text)
                else:
                    row[name] = float(text)
            rows.append(row)
    return rows


def remove_outputs(out: Path, names: Iterable[str]) -> None:
    """Remove OUTDIR/<name> directories (tests and benchmarks that rerun a fleet)."""
    for name in names:
        shutil.rmtree(Path(out) / name, ignore_errors=True)
    (Path(out) / FLEET_CSV).unlink(missing_ok=True)
