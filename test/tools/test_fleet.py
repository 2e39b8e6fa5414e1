"""``rover-stability evaluate BAG [BAG ...] --out OUTDIR``: the fleet on processes (--jobs) and on
a real Dask cluster (a ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, the
conftest fixture ``dask_scheduler``), fleet.csv, a failing bag, the progress bar.

References: each bag's single-bag evaluation (rover_stability.tools.evaluate.evaluate_bag, the
path `evaluate BAG --out DIR` always took) and its CSV read back; the fleet row's numbers are
recomputed here from that CSV with plain numpy.
"""
from __future__ import annotations

import csv
import io
import os
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import copy_bag, corrupt, run_cli

from rover_stability.bag.thesis_bags import generate_bags
from rover_stability.results.table import read_csv
from rover_stability.tools import fleet

#: Short slices (Example 1 around its WARN/ALARM and lift-off; flat ground; a side slope).
SLICES = (("case04_test3", 110.0, 126.0), ("case01_test1", 0.0, 8.0), ("case07_test2", 20.0, 30.0))


@pytest.fixture(scope="module")
def fleet_bags(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory of three short scenario bags and one corrupted bag."""
    root = tmp_path_factory.mktemp("fleet_bags")
    for name, start, end in SLICES:
        generate_bags(root / f"gen_{name}", rate_hz=20.0, names=[name], start=start, end=end)
        (root / f"gen_{name}" / name).rename(root / name)
    bad = copy_bag(root / "case01_test1", root / "zz_corrupted")
    (bad / "case01_test1.mcap").rename(bad / "zz_corrupted.mcap")
    meta = (bad / "metadata.yaml").read_text().replace("case01_test1.mcap", "zz_corrupted.mcap")
    (bad / "metadata.yaml").write_text(meta)
    corrupt(bad, start_fraction=0.2, length=20000)
    return root


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def jobs_out(fleet_bags: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    out = tmp_path_factory.mktemp("fleet") / "jobs"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    result = run_cli(["evaluate", fleet_bags, "--out", out, "--jobs", "2"], env)
    return out, result


def test_fleet_csv_rows(jobs_out: tuple[Path, object], fleet_bags: Path, tmp_path: Path) -> None:
    out, result = jobs_out
    assert result.returncode == 1, result.stdout + result.stderr   # one bag failed
    assert "4 bags" in result.stdout and "1 failed" in result.stdout
    assert "zz_corrupted" in result.stderr and "Traceback" not in result.stderr
    with (out / fleet.FLEET_CSV).open(newline="") as f:
        header = next(csv.reader(f))
    assert tuple(header) == fleet.FLEET_COLUMNS
    rows = {r["bag"]: r for r in fleet.read_fleet_csv(out / fleet.FLEET_CSV)}
    assert list(rows) == ["case01_test1", "case04_test3", "case07_test2", "zz_corrupted"]
    bad = rows["zz_corrupted"]
    assert "zz_corrupted" in bad["error"] and bad["cycles"] is None
    assert not (out / "zz_corrupted").exists()
    for name, start, end in SLICES:
        row = rows[name]
        assert row["error"] == ""
        assert sorted(p.name for p in (out / name).iterdir()) == ["outputs", "outputs.csv"]
        # the single-bag evaluation of the same bag gives the same CSV, bit for bit
        from rover_stability.tools.evaluate import evaluate_bag

        evaluate_bag(fleet_bags / name, tmp_path / name)
        assert (tmp_path / name / "outputs.csv").read_bytes() == (out / name / "outputs.csv").read_bytes()
        table = read_csv(out / name / "outputs.csv")
        t, level = table.t, table.level
        assert row["cycles"] == len(t) == round((end - start) * 20) + 1
        assert row["duration"] == pytest.approx(end - start, abs=1e-9)
        held = np.diff(np.append(t, t[-1] + np.median(np.diff(t))))
        for code, col in enumerate(("share_ok", "share_warn", "share_alarm", "share_unknown")):
            assert row[col] == pytest.approx(held[level == code].sum() / held.sum(), abs=1e-12)
        warn = np.flatnonzero((level == 1) | (level == 2))
        assert row["first_warn"] == (t[warn[0]] if warn.size else None)
        known = level != 3
        i = int(np.nanargmin(np.where(known, table.margin_min, np.nan)))
        assert row["min_margin"] == table.margin_min[i] and row["min_margin_time"] == t[i]
        assert row["tipping_samples"] == int(np.count_nonzero(known & (table.margin_min <= 0)))
    ex1 = rows["case04_test3"]
    # Example 1 in the physical convention: WARN, then ALARM at 113.5 s; the front wheels lift at 123 s
    assert ex1["first_alarm"] == pytest.approx(113.5 - 110.0)
    assert ex1["share_alarm"] > 0 and ex1["tipping_samples"] > 0
    assert "RF 13.0-16.0" in ex1["liftoff"] and "LF 13.0-16.0" in ex1["liftoff"]
    assert rows["case01_test1"]["share_ok"] > 0.99 and rows["case01_test1"]["liftoff"] == ""


def test_cluster_gives_the_same_files_as_jobs(jobs_out: tuple[Path, object], fleet_bags: Path,
                                              dask_scheduler: str, tmp_path: Path) -> None:
    out_jobs, _ = jobs_out
    out = tmp_path / "cluster"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    result = run_cli(["evaluate", fleet_bags, "--out", out, "--scheduler", dask_scheduler], env)
    assert result.returncode == 1, result.stdout + result.stderr   # the corrupted bag
    assert "on dask" in result.stdout and "(2 workers)" in result.stdout
    jobs, cluster = _files(out_jobs), _files(out)
    assert sorted(cluster) == sorted(jobs)
    for name in jobs:
        assert cluster[name] == jobs[name], name
    # the tasks ran in the worker processes (not in the client), spread over both
    from distributed import Client

    def where(_i: int) -> str:
        import time

        from distributed import get_worker

        time.sleep(0.3)
        return str(get_worker().name)

    with Client(dask_scheduler, timeout="30s") as client:
        names = set(client.gather(client.map(where, range(8), pure=False)))
    assert names == {"worker0", "worker1"}


def test_refusals(fleet_bags: Path, tmp_path: Path) -> None:
    dup = tmp_path / "dup"
    copy_bag(fleet_bags / "case01_test1", dup / "case01_test1")
    with pytest.raises(fleet.FleetError, match="two bags are named 'case01_test1'"):
        fleet.collect_bags([fleet_bags, dup])
    with pytest.raises(fleet.FleetError, match="neither a rosbag2 bag"):
        fleet.collect_bags([tmp_path])
    out = tmp_path / "out"
    (out / "case01_test1").mkdir(parents=True)
    with pytest.raises(fleet.FleetError, match="exists already"):
        fleet.evaluate_fleet([fleet_bags / "case01_test1"], out, jobs=1)


def test_progress_bar_only_on_a_terminal() -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    tty, pipe = Tty(), io.StringIO()
    for stream in (tty, pipe):
        bar = fleet.Progress(2, stream=stream)
        bar.update(fleet.error_row("a", "a", ""))
        bar.update(fleet.error_row("b", "b", "broken"))
    assert pipe.getvalue() == ""
    text = tty.getvalue()
    assert "1/2 bags" in text and "2/2 bags, 1 failed" in text and text.endswith("\n")
