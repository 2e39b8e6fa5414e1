"""report.py and `rover-stability report`: the figures exist and are real images, the summary's
numbers equal the CSV's (computed here from the CSV cells), thesis Example 1's loss of contact,
the output directory policy and the command line."""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO_ROOT

os.environ.setdefault("MPLCONFIGDIR", str(REPO_ROOT / "build" / "mplconfig"))
os.environ.setdefault("MPLBACKEND", "Agg")

from results_helpers import cell, csv_rows, example1_table, write_output_bag  # noqa: E402

from rover_stability.cli import main as cli
from rover_stability.results import table as rs  # noqa: E402
from rover_stability.tools import report

WHEELS = ("rf", "rr", "lf", "lr")
EDGES = ("front", "rear", "left", "right")
UNKNOWN_ROWS = (7, 8)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Evaluate-style output dirs of Example 1: thesis (CSV + outputs bag), physical (CSV only),
    and the physical outputs bag on its own, written without attitude values (NaN, as from a
    producer that does not know it) so that the figures with partial data are exercised."""
    root = tmp_path_factory.mktemp("runs")
    paths: dict[str, Path] = {}
    for convention in ("thesis", "physical"):
        table, out, levels = example1_table(convention, UNKNOWN_ROWS)
        run_dir = root / f"example1_{convention}"
        rs.write_csv(table, run_dir / rs.CSV_NAME)
        paths[f"{convention}_csv"] = run_dir / rs.CSV_NAME
        paths[convention] = run_dir
        bag_dir = run_dir / rs.OUTPUT_BAG_NAME if convention == "thesis" else root / "physical_bag"
        write_output_bag(bag_dir, table.t, out, levels, convention, attitude=convention == "thesis")
        paths[f"{convention}_bag"] = bag_dir
    return paths


@pytest.fixture(scope="module")
def full_report(runs: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> report.Summary:
    out = tmp_path_factory.mktemp("report")
    return report.make_report([runs["thesis"], runs["physical_csv"], runs["physical_bag"]], out,
                              labels=["thesis", "physical", "physical (bag)"])


# --- independent computations from the CSV cells -------------------------------------------------
def first_time(rows: list[dict[str, str]], levels: set[str]) -> float | None:
    for row in rows:
        if row["level"] in levels:
            return float(row["t"])
    return None


def lost_intervals(rows: list[dict[str, str]], wheel: str) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    current: list[float] = []
    for row in rows:
        lost = row["level"] != "UNKNOWN" and row[f"contact_{wheel}"] == "0"
        if lost:
            current.append(float(row["t"]))
        elif current:
            out.append((current[0], current[-1]))
            current = []
    if current:
        out.append((current[0], current[-1]))
    return out


def minimum_margin(rows: list[dict[str, str]]) -> tuple[float, str, float]:
    best: tuple[float, str, float] | None = None
    for row in rows:
        value = cell(row, "margin_min")
        if math.isnan(value) or (best is not None and not value < best[0]):
            continue
        edge = min(EDGES, key=lambda e: (cell(row, f"margin_{e}"), EDGES.index(e)))
        best = (value, edge, float(row["t"]))
    assert best is not None
    return best


# --- figures -----------------------------------------------------------------------------------
def test_every_figure_is_written(full_report: report.Summary) -> None:
    assert set(full_report.figures) == set(report.FIGURE_FILES)
    assert full_report.skipped == {}
    assert full_report.omitted == {"attitude": ["physical (bag)"], "decomposition": ["physical"]}
    for key, path in full_report.figures.items():
        assert path == full_report.out / report.FIGURE_FILES[key] and path.is_file()


@pytest.mark.parametrize("key", sorted(report.FIGURE_FILES))
def test_figure_is_a_real_image(full_report: report.Summary, key: str) -> None:
    import matplotlib.image as mpimg

    path = full_report.figures[key]
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 20_000
    image = mpimg.imread(path)
    height, width = image.shape[:2]
    assert height >= 500 and width >= 900, image.shape
    rgb = image[..., :3].reshape(-1, 3)
    assert float(rgb.std()) > 0.01
    packed = np.unique(np.round(rgb * 255).astype(np.int64) @ np.array([65536, 256, 1]))
    assert len(packed) > 50  # lines, text, grid, antialiasing: far from one colour
    colours = np.stack([packed // 65536, packed // 256 % 256, packed % 256], axis=1)
    # each run keeps its colour in every figure (black, green, blue: the thesis's); the bag run
    # has no attitude, the CSV-only physical run no moment decomposition
    absent = {"attitude": (0, 0, 255), "decomposition": (0, 128, 0)}.get(key)
    for colour in ((0, 0, 0), (0, 128, 0), (0, 0, 255)):
        present = bool(np.any(np.all(np.abs(colours - colour) <= 2, axis=1)))
        assert present == (colour != absent), (key, colour)


# --- summary numbers ---------------------------------------------------------------------------
@pytest.mark.parametrize("convention", ["thesis", "physical"])
def test_summary_numbers_equal_the_csv(full_report: report.Summary, runs: dict[str, Path],
                                       convention: str) -> None:
    header, rows = csv_rows(runs[f"{convention}_csv"])
    assert header == list(rs.COLUMNS) + list(rs.SUPPORT_COLUMNS)
    s = full_report.run(convention)
    assert s.rows == len(rows) == 201
    assert s.known_rows == sum(r["level"] != "UNKNOWN" for r in rows)
    assert s.first_alarm == first_time(rows, {"ALARM"})
    assert s.first_warn == first_time(rows, {"WARN", "ALARM"})
    for wheel in WHEELS:
        assert s.contact_loss[wheel] == lost_intervals(rows, wheel), wheel
    value, edge, when = minimum_margin(rows)
    assert (s.min_margin, s.min_margin_edge, s.min_margin_time) == (value, edge, when)
    assert (s.t_start, s.t_end) == (float(rows[0]["t"]), float(rows[-1]["t"]))


def test_example1_loss_of_contact(full_report: report.Summary, runs: dict[str, Path]) -> None:
    """Thesis Example 1 at 5 m/s^2: with the thesis's inertial sign the rear wheels lose contact
    from t = 123 s to the end (200 s); physically the rover tips backwards, so the front wheels
    lift over the same interval."""
    _, rows = csv_rows(runs["thesis_csv"])
    for row in rows:
        t = float(row["t"])
        if t >= 123:
            assert cell(row, "fn_rr") == 0.0 and cell(row, "fn_lr") == 0.0
        elif row["level"] != "UNKNOWN":
            assert cell(row, "fn_rr") > 0.0 and cell(row, "fn_lr") > 0.0
    thesis, physical, bag = (full_report.run(x) for x in ("thesis", "physical", "physical (bag)"))
    assert thesis.contact_loss == {"rf": [], "rr": [(123.0, 200.0)], "lf": [], "lr": [(123.0, 200.0)]}
    assert physical.contact_loss == {"rf": [(123.0, 200.0)], "rr": [], "lf": [(123.0, 200.0)], "lr": []}
    assert bag.contact_loss == physical.contact_loss
    # tipping over the front edge (thesis: the listing's margin stays 0 from 123 s) / the rear
    # edge (physical: the moment about it is negative from 123 s and keeps falling to the end)
    assert (thesis.min_margin, thesis.min_margin_edge, thesis.min_margin_time) == (0.0, "front", 123.0)
    assert (physical.min_margin_edge, physical.min_margin_time) == ("rear", 200.0) and physical.min_margin < 0
    _, prow = csv_rows(runs["physical_csv"])
    tipping = [float(r["t"]) for r in prow if r["level"] != "UNKNOWN" and cell(r, "margin_min") < 0]
    assert tipping[0] == 123.0 and tipping[-1] == 200.0 and len(tipping) == 78
    assert all(r["tipping"] == "1" and r["margin_min_edge"] == "rr-lr" for r in prow if float(r["t"]) >= 123)
    assert physical.first_alarm is not None and physical.first_alarm <= 123.0
    assert thesis.first_alarm is not None and thesis.first_alarm <= 123.0


def test_bag_run_summary_equals_its_csv_twin(full_report: report.Summary) -> None:
    a, b = full_report.run("physical"), full_report.run("physical (bag)")
    for name in ("rows", "known_rows", "first_warn", "first_alarm", "contact_loss", "min_margin",
                 "min_margin_edge", "min_margin_time"):
        assert getattr(a, name) == getattr(b, name), name
    assert a.has_attitude and not b.has_attitude
    assert not a.has_decomposition and b.has_decomposition
    assert b.meta["convention"] == "physical"


def test_summary_markdown(full_report: report.Summary) -> None:
    text = full_report.summary_path.read_text(encoding="utf-8")
    assert text == full_report.to_markdown()
    assert "| thesis |" in text and "| physical (bag) |" in text
    assert "RR [123, 200] s; LR [123, 200] s" in text
    assert "RF [123, 200] s; LF [123, 200] s" in text
    for name in report.FIGURE_FILES.values():
        assert name in text


# --- skipped figures, the output directory -----------------------------------------------------
def test_csv_only_report_skips_the_decomposition(runs: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "report"
    out.mkdir()
    (out / "mine.txt").write_text("not the report's", encoding="utf-8")
    (out / report.FIGURE_FILES["decomposition"]).write_bytes(b"stale")
    summary = report.make_report([runs["physical_csv"]], out)
    assert "decomposition" in summary.skipped and "decomposition" not in summary.figures
    assert not (out / report.FIGURE_FILES["decomposition"]).exists()
    assert (out / "mine.txt").read_text(encoding="utf-8") == "not the report's"
    assert "skipped" in summary.to_markdown()
    assert summary.runs[0].label == "example1_physical"  # the evaluate dir's name


def test_bag_only_report_skips_the_attitude(runs: dict[str, Path], tmp_path: Path) -> None:
    summary = report.make_report([runs["physical_bag"]], tmp_path / "r")
    assert "attitude" in summary.skipped and "decomposition" in summary.figures
    assert summary.runs[0].label == "physical_bag"


def test_bag_with_the_attitude_draws_it(runs: dict[str, Path], tmp_path: Path) -> None:
    """The node's and evaluate's bags carry the attitude (UniversalMoment.attitude)."""
    summary = report.make_report([runs["thesis"] / rs.OUTPUT_BAG_NAME], tmp_path / "r")
    assert "attitude" in summary.figures and summary.skipped == {}
    assert summary.runs[0].has_attitude and summary.runs[0].has_decomposition


def test_labels_and_tables(runs: dict[str, Path], tmp_path: Path) -> None:
    """Tables are accepted beside paths; equal names get their position; a label count that does
    not match is refused (before anything is drawn)."""
    with pytest.raises(ValueError, match="2 labels for 1 results"):
        report.make_report([runs["physical_csv"]], tmp_path / "a", labels=["x", "y"])
    assert not (tmp_path / "a").exists()
    table, _, _ = example1_table("thesis")
    summary = report.make_report([table, runs["physical_csv"], runs["physical_csv"]], tmp_path / "b")
    assert [r.label for r in summary.runs] == ["example1_thesis", "example1_physical (2)", "example1_physical (3)"]
    assert "decomposition" in summary.figures      # the table carries the moment's parts


def test_contact_loss_intervals_unit() -> None:
    t = np.arange(8.0)
    contact = np.array([1, 0, 0, 1, 0, 0, 0, np.nan])
    level = np.array([0, 2, 2, 0, 2, 3, 2, 3], dtype=np.uint8)
    assert report.contact_loss_intervals(t, contact, level) == [(1.0, 2.0), (4.0, 4.0), (6.0, 6.0)]


# --- command line ------------------------------------------------------------------------------
def test_report_is_registered() -> None:
    sub = cli.registered()["report"]
    assert sub.run.__module__ == "rover_stability.cli.commands.report"


def test_cli_report(runs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    code = cli.main(["report", str(runs["thesis"]), str(runs["physical_csv"]), "--out", str(out),
                     "--labels", "thesis", "physical"])
    printed = capsys.readouterr().out
    assert code == 0
    assert printed.startswith((out / report.SUMMARY_FILE).read_text(encoding="utf-8"))
    assert "RR [123, 200] s" in printed
    for name in report.FIGURE_FILES.values():
        assert (out / name).is_file()


def test_cli_report_errors(runs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "missing.csv"
    assert cli.main(["report", str(missing), "--out", str(tmp_path / "x")]) == 1
    assert str(missing) in capsys.readouterr().err
    assert cli.main(["report", str(runs["physical_csv"]), "--out", str(tmp_path / "y"),
                     "--labels", "a", "b"]) == 2
    assert "2 --labels for 1 results" in capsys.readouterr().err
    assert cli.main(["report", str(runs["physical_csv"])]) == 2
    assert "--out DIR" in capsys.readouterr().err
    assert cli.main(["report", "--out", str(tmp_path / "z")]) == 2
    assert cli.build_parser().parse_args(["report"]).command == "report"
