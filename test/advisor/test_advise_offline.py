"""Issue 21, item 3 and the evaluate columns: ``rover-stability advise BAG --out DIR`` writes
DIR/advice.csv with exactly the issue's columns, and ``evaluate --sensitivity`` appends the
dmargin_d_<joint> columns, on a short slice of Example 1 (the rear wheels lift off at 123 s)."""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import cli_in_process

from rover_stability.advisor.sensitivity import margin_sensitivity
from rover_stability.bag.thesis_bags import generate_bags
from rover_stability.model.rover_model import RoverModel
from rover_stability.model.rover_parameters import load_params

SCENARIO, START, END, RATE = "case04_test3", 121.0, 124.0, 2.0
ADVICE_COLUMNS = ("t,status,differential_r,differential_l,conjunctional_r,conjunctional_l,shoulder_rf,shoulder_rr,"
                  "shoulder_lf,shoulder_lr,roll,pitch,support,margin_min_per_weight,advised_margin_min_per_weight,"
                  "gain").split(",")
SENSITIVITY_COLUMNS = [f"dmargin_d_{j}" for j in ("differential_r", "differential_l", "conjunctional_r",
                                                   "conjunctional_l", "shoulder_rf", "shoulder_rr", "shoulder_lf",
                                                   "shoulder_lr")]


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("bags") / "short"
    generate_bags(folder, rate_hz=RATE, names=[SCENARIO], start=START, end=END)
    return folder / SCENARIO


def rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def test_advise_writes_the_issues_columns_never_worse(short_bag: Path, tmp_path: Path) -> None:
    ev = cli_in_process(["evaluate", short_bag, "--out", tmp_path / "ev", "--no-bag"])
    assert ev.returncode == 0, ev.stderr
    # into the evaluate DIR: beside the run, where the report finds it
    res = cli_in_process(["advise", short_bag, "--out", tmp_path / "ev", "--max-step", "0.1", "--stride", "2"])
    assert res.returncode == 0, res.stderr
    header, advice = rows(tmp_path / "ev" / "advice.csv")
    assert header == ADVICE_COLUMNS
    _, table = rows(tmp_path / "ev" / "outputs.csv")
    table = table[::2]                                    # --stride 2: every other cycle
    assert len(advice) == len(table)
    weight = load_params().weight
    statuses = set()
    for a, e in zip(advice, table):
        assert float(a["t"]) == float(e["t"])
        statuses.add(a["status"])
        if e["level"] == "UNKNOWN":
            assert a["status"] == "UNKNOWN" and all(a[c] == "" for c in ADVICE_COLUMNS[2:])
            continue
        assert a["status"] in ("IMPROVED", "ALREADY_BEST", "INFEASIBLE")
        # the current margin is the evaluation's, the advice never worse, the gain their difference
        assert float(a["margin_min_per_weight"]) == pytest.approx(float(e["margin_min"]) / weight, abs=1e-9)
        assert a["support"] == e["support"]
        gain = float(a["advised_margin_min_per_weight"]) - float(a["margin_min_per_weight"])
        assert gain >= 0.0 and float(a["gain"]) == pytest.approx(gain, abs=1e-12)
        assert all(math.isfinite(float(a[c])) for c in ADVICE_COLUMNS[2:12])
    assert "IMPROVED" in statuses
    # the report finds the advice beside the run and draws it (make_report's full set of figures
    # takes seconds: the figure alone here)
    from rover_stability.results.table import load_results
    from rover_stability.tools import report

    run = report._Run(load_results(tmp_path / "ev"), "ev", report.RUN_COLOURS[0])
    found = report._advice_beside(run.table)
    assert found is not None and found["status"].tolist() == [a["status"] for a in advice]
    png = report._plot_advice([(run, found)], tmp_path / report.ADVICE_FIGURE)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # several bags: DIR/<bag>/advice.csv, one worker process per bag (the same rows)
    many = cli_in_process(["advise", short_bag, short_bag.with_suffix(".missing"), "--out", tmp_path / "many",
                           "--max-step", "0.1", "--stride", "2", "--jobs", "2"])
    assert many.returncode == 1 and "case04_test3.missing" in many.stderr     # the missing bag, named
    assert rows(tmp_path / "many" / short_bag.name / "advice.csv")[1] == advice
    bad = cli_in_process(["advise", short_bag, "--out", tmp_path / "bad", "--joints", "wheel_rf"])
    assert bad.returncode == 2 and "unknown joints" in bad.stderr


def test_evaluate_sensitivity_columns_equal_the_cycles(short_bag: Path, tmp_path: Path) -> None:
    """The batch evaluation's columns equal margin_sensitivity on the per-cycle pipeline's results."""
    from rover_stability.tools.evaluate import run_bag

    res = cli_in_process(["evaluate", short_bag, "--out", tmp_path / "ev", "--no-bag", "--sensitivity"])
    assert res.returncode == 0, res.stderr
    header, table = rows(tmp_path / "ev" / "outputs.csv")
    assert header[-8:] == SENSITIVITY_COLUMNS and header.index("ay_max") == len(header) - 9
    ev = run_bag(short_bag, method="cycle")
    rover = RoverModel(ev.settings.rover)
    checked = 0
    for row, c in zip(table, ev.cycles):
        got = np.array([float(row[k]) if row[k] else math.nan for k in SENSITIVITY_COLUMNS])
        if c.output is None:
            assert np.isnan(got).all()
            continue
        s = margin_sensitivity(rover, c.model_input, c.output)
        np.testing.assert_allclose(got, s.derivative, rtol=0, atol=1e-9)
        checked += s.valid
    assert checked >= len(table) // 2
