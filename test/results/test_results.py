"""results.py: the contract's columns, exact CSV round trips, tables from model outputs, pipeline
cycles and a real MCAP output bag (written here with rosbags), load_results and bad input."""
from __future__ import annotations

import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import REPO_ROOT
from results_helpers import CONTRACT_COLUMNS, STAMP0_NS, SUPPORT_COLUMNS, example1, example1_table, write_output_bag

from rover_stability.model.margins import UNKNOWN
from rover_stability.results import table as rs

CONVENTIONS = ("thesis", "physical")
UNKNOWN_ROWS = (0, 7, 8, 150)


def contract_columns_from_doc() -> list[str]:
    """The column list as docs/CONTRACT.md states it."""
    text = (REPO_ROOT / "docs" / "CONTRACT.md").read_text(encoding="utf-8")
    match = re.search(r"Columns, exactly and in this order[^`]*`([^`]+)`", text)
    assert match, "CONTRACT.md: results columns not found"
    return [c.strip() for c in match.group(1).replace("\n", " ").split(",")]


def optional_columns_from_doc() -> list[str]:
    text = (REPO_ROOT / "docs" / "CONTRACT.md").read_text(encoding="utf-8")
    match = re.search(r"Appended later by the\s+peer-criteria issue: `([^`]+)`", text)
    assert match, "CONTRACT.md: appended columns not found"
    support = re.search(r"Appended by the\s+support-polygon issue \(11\): `([^`]+)`", text)
    assert support, "CONTRACT.md: the support-polygon columns not found"
    envelope = re.search(r"Then by the supervisor\s+issue \(14\): `([^`]+)`", text)
    assert envelope, "CONTRACT.md: the envelope columns not found"
    sensitivity = re.search(
        r"Then by the configuration-advisor\s+issue \(21\)[^`]*`evaluate --sensitivity`:\s+`([^`]+)`", text)
    assert sensitivity, "CONTRACT.md: the sensitivity columns not found"
    return [c.strip() for c in ",".join(m.group(1) for m in (match, support, envelope, sensitivity)).split(",")]


# --- columns -----------------------------------------------------------------------------------
def test_columns_are_the_contract() -> None:
    assert list(rs.COLUMNS) == CONTRACT_COLUMNS == contract_columns_from_doc()
    assert list(rs.OPTIONAL_COLUMNS) == optional_columns_from_doc()
    table, _, _ = example1_table("thesis")
    assert table.columns == CONTRACT_COLUMNS + SUPPORT_COLUMNS


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_csv_header_is_exactly_the_contract(convention: str, tmp_path: Path) -> None:
    table, _, _ = example1_table(convention)
    path = rs.write_csv(table, tmp_path / "outputs.csv")
    first = path.read_text(encoding="utf-8").splitlines()[0]
    assert first == ",".join(CONTRACT_COLUMNS + SUPPORT_COLUMNS)


# --- from the model ----------------------------------------------------------------------------
@pytest.mark.parametrize("convention", CONVENTIONS)
def test_table_from_model_columns(convention: str) -> None:
    t, out, levels = example1(convention)
    table = rs.table_from_model(t, out, levels)
    assert len(table) == len(t) == 201
    assert table.level.dtype == np.uint8
    np.testing.assert_array_equal(table.t, t)
    np.testing.assert_array_equal(table.stack(["roll", "pitch", "yaw"]), out.attitude)
    np.testing.assert_array_equal(table.stack(rs.FORCE_COLUMNS), out.normal_force)
    np.testing.assert_array_equal(table.stack(rs.CONTACT_COLUMNS), out.in_contact.astype(float))
    np.testing.assert_array_equal(table.stack(rs.MOMENT_COLUMNS), out.universal_moment)
    np.testing.assert_array_equal(table.stack(rs.CRITICAL_COLUMNS), out.critical_moments)
    np.testing.assert_array_equal(table.stack(rs.MARGIN_COLUMNS), out.margin)
    np.testing.assert_array_equal(table.margin_min, out.margin_min)
    np.testing.assert_array_equal(table.level, levels)
    for part in rs.MOMENT_PARTS:
        np.testing.assert_array_equal(table.decomposition[part], getattr(out, part))


def test_unknown_rows_are_nan_except_t() -> None:
    table, _, _ = example1_table("thesis", UNKNOWN_ROWS)
    for name in rs.VALUE_COLUMNS:
        col = table.column(name)
        assert np.all(np.isnan(col[list(UNKNOWN_ROWS)])), name
        assert np.all(np.isfinite(np.delete(col, UNKNOWN_ROWS))), name
    assert np.all(np.isfinite(table.t))
    assert list(np.flatnonzero(~table.known)) == list(UNKNOWN_ROWS)
    assert np.all(np.isnan(table.decomposition["moment_normal"][list(UNKNOWN_ROWS)]))


def test_table_from_model_rejects_mismatched_lengths() -> None:
    t, out, levels = example1("thesis")
    with pytest.raises(ValueError, match="shape"):
        rs.table_from_model(t[:-1], out, levels)
    with pytest.raises(ValueError, match="optional column"):
        rs.table_from_model(t, out, levels, optional={"bogus": t})


def test_table_from_cycles_equals_table_from_model() -> None:
    t, out, levels = example1("physical")
    levels = levels.copy()
    levels[list(UNKNOWN_ROWS)] = UNKNOWN
    stamp0_ns = 1_234_500_000_000
    cycles = [SimpleNamespace(stamp_ns=stamp0_ns + round(float(t[i]) * 1e9), level=int(levels[i]),
                              output=None if levels[i] == UNKNOWN else out.sample(i), reason="")
              for i in range(len(t))]
    table = rs.table_from_cycles(cycles)
    t_ns = np.array([c.stamp_ns for c in cycles]) - stamp0_ns       # the integer-ns time axis
    expected = rs.table_from_model(t_ns / 1e9, out, levels)
    assert table.equals(expected)
    assert table.t0 == stamp0_ns * 1e-9
    for part in rs.MOMENT_PARTS:
        np.testing.assert_array_equal(table.decomposition[part], expected.decomposition[part])
    shifted = rs.table_from_cycles(cycles, t0_ns=stamp0_ns - 10_000_000_000)
    np.testing.assert_allclose(shifted.t, t + 10.0, atol=1e-9)


# --- CSV round trip ----------------------------------------------------------------------------
def _with_optional(table: rs.ResultTable) -> rs.ResultTable:
    n = len(table)
    rng = np.random.default_rng(7)
    cols = table.to_columns()
    for name in rs.CRITERIA_COLUMNS + rs.ENVELOPE_COLUMNS + rs.SENSITIVITY_COLUMNS:
        values = rng.normal(size=n) * 10.0 ** rng.integers(-12, 12, size=n)
        values[~table.known] = np.nan
        cols[name] = values
    cols["time_to_tip"][3] = math.inf
    cols["ax_max"][3], cols["ay_min"][4] = math.inf, -math.inf     # unbounded envelope sides
    cols["dsm_min"][4] = -0.0
    cols["mu_z"][5] = 5e-324  # the smallest subnormal
    return rs.ResultTable.from_columns(cols)


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_csv_round_trip_is_exact(convention: str, tmp_path: Path) -> None:
    table, _, _ = example1_table(convention, UNKNOWN_ROWS)
    back = rs.read_csv(rs.write_csv(table, tmp_path / "outputs.csv"))
    assert back.equals(table)
    assert back.columns == CONTRACT_COLUMNS + SUPPORT_COLUMNS
    # row by row, bit for bit
    for name in table.columns:
        a, b = table.column(name), back.column(name)
        if name in rs.TEXT_COLUMNS:
            assert a.tolist() == b.tolist(), name
        elif name != "level":
            assert a.view(np.uint64).tolist() == b.view(np.uint64).tolist(), name
    assert back.source == tmp_path / "outputs.csv" and back.name == tmp_path.name


def test_csv_round_trip_with_optional_columns(tmp_path: Path) -> None:
    table = _with_optional(example1_table("thesis", UNKNOWN_ROWS)[0])
    path = rs.write_csv(table, tmp_path / "run.csv")
    header = path.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert header == CONTRACT_COLUMNS + list(rs.OPTIONAL_COLUMNS)
    back = rs.read_csv(path)
    assert back.equals(table)
    assert back.time_to_tip[3] == math.inf and math.copysign(1.0, back.dsm_min[4]) == -1.0
    assert back.mu_z[5] == 5e-324


def test_csv_time_to_tip_cells(tmp_path: Path) -> None:
    """time_to_tip: empty on a known row = no crossing predicted (+inf); empty on an UNKNOWN row
    like every numeric cell; an unknown prediction on a known row is written 'nan'."""
    table = _with_optional(example1_table("thesis", UNKNOWN_ROWS)[0])
    table.time_to_tip[[3, 5]] = [math.inf, 0.0]
    table.time_to_tip[6] = math.nan
    assert table.known[[3, 5, 6]].all() and not table.known[7]
    path = rs.write_csv(table, tmp_path / "ttt.csv")
    rows = [line.split(",") for line in path.read_text(encoding="utf-8").splitlines()[1:]]
    ttt = path.read_text(encoding="utf-8").splitlines()[0].split(",").index("time_to_tip")
    assert [rows[i][ttt] for i in (3, 5, 6, 7)] == ["", "0.0", "nan", ""]
    back = rs.read_csv(path)
    assert back.equals(table)
    assert back.time_to_tip[3] == math.inf and math.isnan(back.time_to_tip[6]) and math.isnan(back.time_to_tip[7])


def test_csv_cells(tmp_path: Path) -> None:
    """NaN as empty cells, contact as 0/1, level by name."""
    table, _, _ = example1_table("thesis", UNKNOWN_ROWS)
    lines = rs.write_csv(table, tmp_path / "o.csv").read_text(encoding="utf-8").splitlines()
    rows = [line.split(",") for line in lines[1:]]
    assert len(rows) == 201
    level = len(CONTRACT_COLUMNS) - 1
    unknown = rows[7]
    assert unknown[level] == "UNKNOWN" and unknown[0] == "7.0" and set(unknown[1:level] + unknown[level + 1:]) == {""}
    known = rows[130]
    assert known[level] == "ALARM"
    contact = known[8:12]
    assert contact == ["1", "0", "1", "0"]  # thesis convention: the rear wheels are off at 130 s
    assert {r[level] for r in rows} == {"OK", "WARN", "ALARM", "UNKNOWN"}
    # the support columns: all four wheels may carry load, the minimum on the front edge, and
    # tipping (the rear wheels lifted: the front wheels alone cannot balance the load)
    assert known[level + 1:] == ["rf+rr+lf+lr", "rf-lf", "1"]
    assert rows[10][level + 1:] == ["rf+rr+lf+lr", "rf-lf", "0"]


def test_write_csv_empty_table(tmp_path: Path) -> None:
    cols = {c: np.zeros(0) for c in rs.COLUMNS}
    table = rs.ResultTable.from_columns(cols)
    back = rs.read_csv(rs.write_csv(table, tmp_path / "empty.csv"))
    assert len(back) == 0 and back.equals(table)


# --- the fast CSV writer against the cell-by-cell definition ----------------------------------
def _awkward_doubles(n: int, seed: int = 11) -> np.ndarray:
    """Random doubles of every kind: random bit patterns (all exponents, subnormals, NaN, inf),
    decimals of every magnitude, rounded ones (short reprs), and each side of the bounds where
    repr or the fast formatter change notation (1e-9, 1e-5, 1e-4, 1e16)."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2**64 - 1, size=n, dtype=np.uint64, endpoint=True).view(np.float64)
    sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
    decimal = sign * 10.0 ** rng.uniform(-330, 308, n)
    rounded = np.round(sign * 10.0 ** rng.uniform(-12, 17, n), rng.integers(0, 12))
    bounds = []
    for e in range(-12, 18):
        p = 10.0 ** e
        bounds += [p, np.nextafter(p, 0.0), np.nextafter(p, np.inf), 2.5 * p, 9.999999999999999 * p]
    bounds_arr = np.array(bounds + [0.0, -0.0, math.inf, -math.inf, math.nan, 5e-324, 1.7976931348623157e308])
    return np.concatenate([bits, decimal, rounded, bounds_arr, -bounds_arr])


@pytest.mark.parametrize("fast", [True, False], ids=["orjson", "repr-fallback"])
def test_float_cells_are_repr(fast: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """float_cells == repr (NaN empty) on every kind of double, with orjson and without it."""
    if not fast:
        monkeypatch.setattr(rs, "_orjson", lambda: None)
    values = _awkward_doubles(60_000)
    expected = ["" if v != v else repr(v) for v in values.tolist()]
    assert rs.float_cells(values) == expected
    assert rs.float_cells(values[::-3]) == expected[::-3]        # a strided view
    assert rs.float_cells(np.full(5, np.nan)) == [""] * 5 and rs.float_cells(np.zeros(0)) == []


def _awkward_table() -> rs.ResultTable:
    """Example 1 (physical) with UNKNOWN rows, the optional columns, time_to_tip +inf/NaN/-inf on
    known and UNKNOWN rows, contact and tipping values other than 0/1, and doubles of every kind
    in the float columns."""
    table = _with_optional(example1_table("physical", UNKNOWN_ROWS)[0])
    cols = table.to_columns()
    n = len(table)
    values = _awkward_doubles(n, seed=3)
    cols["roll"] = values[:n].copy()
    cols["mu_x"] = values[-n:].copy()
    cols["time_to_tip"][[3, 5, 6, 7, 9]] = [math.inf, -math.inf, math.nan, math.inf, 1e-7]
    cols["contact_rf"][[10, 11, 12]] = [0.5, -0.0, math.nan]
    cols["tipping"][[13, 14]] = [2.0, math.inf]
    return rs.ResultTable.from_columns(cols)


@pytest.mark.parametrize("fast", [True, False], ids=["orjson", "repr-fallback"])
def test_write_csv_equals_the_cell_definition(fast: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """write_csv's file is byte for byte write_csv_reference's (every cell through _cell), on a
    table with NaN, +-inf, UNKNOWN rows, flags other than 0/1 and every time_to_tip case, and on
    the evaluate tables of thesis bags in both conventions; with orjson and without it."""
    from rover_stability.tools.evaluate import run_bag

    if not fast:
        monkeypatch.setattr(rs, "_orjson", lambda: None)

    tables = [_awkward_table(), rs.ResultTable.from_columns({c: np.zeros(0) for c in rs.COLUMNS})]
    for bag, convention in (("case04_test3", "physical"), ("case04_test3", "thesis"), ("case10_test3", "physical"),
                            ("case07_test1", "thesis")):
        tables.append(run_bag(REPO_ROOT / "bags" / "thesis" / bag, convention=convention).table())
    for k, table in enumerate(tables):
        fast = rs.write_csv(table, tmp_path / f"fast{k}.csv").read_bytes()
        reference = rs.write_csv_reference(table, tmp_path / f"ref{k}.csv").read_bytes()
        assert fast == reference, k
    assert b",inf," in (tmp_path / "fast0.csv").read_bytes()                 # the awkward cells are there


# --- bad CSV -----------------------------------------------------------------------------------
def _good_csv(tmp_path: Path) -> Path:
    table, _, _ = example1_table("thesis", UNKNOWN_ROWS)
    return rs.write_csv(table, tmp_path / "good.csv")


@pytest.mark.parametrize("mutate, message", [
    (lambda lines: [lines[0].replace("fn_rr,fn_lf", "fn_lf,fn_rr")] + lines[1:], "header"),
    (lambda lines: [lines[0] + ",extra"] + [l + ",1" for l in lines[1:]], "trailing columns"),
    (lambda lines: lines[:2] + [lines[2].replace("OK", "FINE")] + lines[3:], "level 'FINE'"),
    (lambda lines: [lines[0]] + [lines[1].rsplit(",", 2)[0] + ",OK"] + lines[2:], "cells"),
    (lambda lines: [lines[0]] + ["x" + lines[1]] + lines[2:], "not a number"),
    (lambda lines: [lines[0]] + ["," + lines[1].split(",", 1)[1]] + lines[2:], "'t' is empty"),
    (lambda lines: [lines[0]] + [lines[2].replace(",1,1,1,1,", ",1,2,1,1,", 1)] + lines[3:], "contact"),
    (lambda lines: [], "empty file"),
])
def test_read_csv_rejects_malformed(tmp_path: Path, mutate, message: str) -> None:
    good = _good_csv(tmp_path)
    lines = good.read_text(encoding="utf-8").splitlines()
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(mutate(lines)) + "\n", encoding="utf-8")
    with pytest.raises(rs.ResultsError, match=re.escape(str(bad))) as info:
        rs.read_csv(bad)
    assert message in str(info.value)


def test_read_csv_missing_file(tmp_path: Path) -> None:
    with pytest.raises(rs.ResultsError, match="no such results file"):
        rs.read_csv(tmp_path / "nope.csv")


# --- the output bag ----------------------------------------------------------------------------
@pytest.mark.parametrize("convention", CONVENTIONS)
def test_table_from_output_bag_equals_the_table_written(convention: str, tmp_path: Path) -> None:
    table, out, levels = example1_table(convention, UNKNOWN_ROWS)
    bag = write_output_bag(tmp_path / "outputs", table.t, out, levels, convention)
    assert (bag / "metadata.yaml").is_file() and len(list(bag.glob("*.mcap"))) == 1
    got = rs.table_from_output_bag(bag)
    assert got.columns == table.columns and len(got) == len(table)
    # the attitude comes from UniversalMoment.attitude
    assert got.has_attitude
    assert got.equals(table)
    for part in rs.MOMENT_PARTS:
        np.testing.assert_array_equal(got.decomposition[part], table.decomposition[part])
    assert got.t0 == STAMP0_NS / 1e9
    assert got.meta == {"convention": convention, "criterion": "thesis_moment"}
    assert got.notes == []
    # the .mcap file alone, and through load_results
    (mcap,) = bag.glob("*.mcap")
    assert rs.table_from_output_bag(mcap).equals(got)
    assert rs.load_results(bag).equals(got)
    assert rs.load_results(mcap).equals(got)
    # t relative to another origin
    shifted = rs.table_from_output_bag(bag, t0=STAMP0_NS / 1e9 - 2.0)
    np.testing.assert_allclose(shifted.t, table.t + 2.0, rtol=0, atol=1e-6)  # float epoch s: ~0.2 us


def test_output_bag_at_10_hz_keeps_t_exact(tmp_path: Path) -> None:
    table, out, levels = example1_table("physical", rate=10.0)
    bag = write_output_bag(tmp_path / "bag10", table.t, out, levels, "physical")
    got = rs.table_from_output_bag(bag)
    np.testing.assert_array_equal(got.t, table.t)
    np.testing.assert_array_equal(got.margin_min, table.margin_min)


def test_output_bag_row_without_a_numeric_topic(tmp_path: Path) -> None:
    table, out, levels = example1_table("thesis")
    bag = write_output_bag(tmp_path / "gap", table.t, out, levels, "thesis",
                           drop={("/stability/normal_forces", 20), ("/stability/critical_moments", 21)})
    got = rs.table_from_output_bag(bag)
    assert got.level[20] == levels[20] and got.level[20] != UNKNOWN
    assert np.all(np.isnan(got.stack(rs.FORCE_COLUMNS + rs.CONTACT_COLUMNS)[20]))
    assert np.all(np.isnan(got.stack(rs.CRITICAL_COLUMNS)[21]))
    assert got.mu_y[20] == table.mu_y[20] and got.margin_min[21] == table.margin_min[21]
    assert any("/stability/normal_forces" in n for n in got.notes)
    assert any("/stability/critical_moments" in n for n in got.notes)


def test_output_bag_with_criteria_gives_the_optional_columns(tmp_path: Path) -> None:
    base, out, levels = example1_table("thesis", UNKNOWN_ROWS)
    table = _with_optional(base)
    criteria = {c: table.column(c) for c in rs.CRITERIA_COLUMNS}
    bag = write_output_bag(tmp_path / "crit", table.t, out, levels, "thesis", criteria=criteria)
    got = rs.table_from_output_bag(bag)
    # the bag has no limits, and no sensitivity (an evaluate --sensitivity CSV column only)
    present = [c for c in rs.OPTIONAL_COLUMNS if c not in rs.ENVELOPE_COLUMNS + rs.SENSITIVITY_COLUMNS]
    assert got.columns == CONTRACT_COLUMNS + present
    for c in present:
        np.testing.assert_array_equal(got.column(c), table.column(c))


def test_output_bag_without_margins(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from rover_stability.bag.typestore import typestore

    bag = tmp_path / "other"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection("/chatter", "std_msgs/msg/String", typestore=typestore())
    with pytest.raises(rs.ResultsError, match=r"no /stability/margin messages.*/chatter"):
        rs.table_from_output_bag(bag)


def test_unreadable_bag(tmp_path: Path) -> None:
    bad = tmp_path / "broken.mcap"
    bad.write_bytes(b"not an mcap file")
    with pytest.raises(rs.ResultsError, match=re.escape(str(bad))):
        rs.table_from_output_bag(bad)


# --- load_results ------------------------------------------------------------------------------
def test_load_results_evaluate_dir(tmp_path: Path) -> None:
    table, out, levels = example1_table("thesis", UNKNOWN_ROWS)
    run_dir = tmp_path / "case4_test3"
    rs.write_csv(table, run_dir / rs.CSV_NAME)
    only_csv = rs.load_results(run_dir)
    assert only_csv.equals(table) and only_csv.name == "case4_test3"
    assert only_csv.decomposition is None
    # with the outputs bag beside the CSV: the CSV's rows (attitude included), the bag's parts
    write_output_bag(run_dir / rs.OUTPUT_BAG_NAME, table.t, out, levels, "thesis")
    both = rs.load_results(run_dir)
    assert both.equals(table) and both.has_attitude
    for part in rs.MOMENT_PARTS:
        np.testing.assert_array_equal(both.decomposition[part], table.decomposition[part])
    assert both.meta["convention"] == "thesis"
    # only the bag: the same rows, the attitude included
    (run_dir / rs.CSV_NAME).unlink()
    bag_only = rs.load_results(run_dir)
    assert bag_only.name == "case4_test3" and bag_only.has_attitude
    assert bag_only.decomposition is not None and bag_only.equals(table)


def test_output_bag_without_attitude_values(tmp_path: Path) -> None:
    """A producer that leaves UniversalMoment.attitude NaN: the attitude columns are NaN."""
    table, out, levels = example1_table("physical", UNKNOWN_ROWS)
    bag = write_output_bag(tmp_path / "no_att", table.t, out, levels, "physical", attitude=False)
    got = rs.table_from_output_bag(bag)
    assert not got.has_attitude and np.all(np.isnan(got.stack(rs.ATTITUDE_COLUMNS)))
    expected = rs.ResultTable.from_columns(
        {**table.to_columns(), **{c: np.full(len(table), np.nan) for c in rs.ATTITUDE_COLUMNS}})
    assert got.equals(expected)


def test_load_results_dir_with_a_different_bag(tmp_path: Path) -> None:
    table, _, _ = example1_table("thesis")
    _, out_p, levels_p = example1_table("physical")
    run_dir = tmp_path / "mixed"
    rs.write_csv(table, run_dir / rs.CSV_NAME)
    write_output_bag(run_dir / rs.OUTPUT_BAG_NAME, table.t, out_p, levels_p, "physical")
    got = rs.load_results(run_dir)
    assert got.equals(table) and got.decomposition is None
    assert any("rows differ" in n for n in got.notes)


def test_load_results_bad_paths(tmp_path: Path) -> None:
    with pytest.raises(rs.ResultsError, match="no such results file or directory"):
        rs.load_results(tmp_path / "missing")
    empty = tmp_path / "empty_dir"
    empty.mkdir()
    with pytest.raises(rs.ResultsError, match=re.escape(str(empty))):
        rs.load_results(empty)
    other = tmp_path / "notes.txt"
    other.write_text("hello", encoding="utf-8")
    with pytest.raises(rs.ResultsError, match="unknown results format"):
        rs.load_results(other)


def test_a_level_code_outside_the_levels_is_refused() -> None:
    with pytest.raises(ValueError, match="level codes"):
        cols = {c: np.zeros(1) for c in rs.COLUMNS}
        cols["level"] = np.array([4])
        rs.ResultTable.from_columns(cols)


def test_support_columns_by_lookup_are_the_names() -> None:
    """The support and margin_min_edge columns (by lookup) are support_name / pair_name of each row."""
    from rover_stability.model.support import NO_EDGE, pair_name, support_name

    rng = np.random.default_rng(5)
    support = rng.random((300, 4)) < 0.5
    edge = rng.choice([0, 1, 2, 3, 4, 5, NO_EDGE], 300).astype(np.uint8)
    cols = rs._support_columns(SimpleNamespace(support=support, margin_min_edge=edge, tipping=support[:, 0]))
    assert cols["support"].tolist() == [support_name(m) for m in support]
    assert cols["margin_min_edge"].tolist() == [pair_name(int(k)) for k in edge]
    assert cols["tipping"].tolist() == support[:, 0].astype(float).tolist()
