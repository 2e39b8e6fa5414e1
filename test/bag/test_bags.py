"""The thesis scenario bags (bags/thesis, ``rover-stability scenarios``) and the bag reader.

The committed bags are checked against a regeneration, against the scenario series they come
from, and through an independent reader (mcap + mcap-ros2-support). Broken bags must give a
BagError naming the file and the topic.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bag_helpers import (
    assert_bags_close,
    cli_in_process,
    copy_bag,
    corrupt,
    mcap_file,
    mcap_trees,
    metadata,
    rosbags_trees,
    truncate,
    write_bag_without,
)
from conftest import REPO_ROOT

from rover_stability.bag import bag_io as bagio
from rover_stability.model.frames import JOINTS
from rover_stability.model.rover_parameters import load_params
from rover_stability.scenarios.thesis_scenarios import generate, get_scenario, list_scenarios

THESIS = REPO_ROOT / "bags" / "thesis"
RATE = 20.0
EPOCH_NS = 1_700_000_000 * 10**9
INPUTS = {"/imu/data": "sensor_msgs/msg/Imu", "/terrain": "rover_stability_msgs/msg/TerrainContact",
          "/joint_states": "sensor_msgs/msg/JointState"}


def index() -> dict[str, Any]:
    import yaml

    return yaml.safe_load((THESIS / "index.yaml").read_text(encoding="utf-8"))


# --- the committed folder ------------------------------------------------------------------------
def test_committed_folder_has_every_scenario_and_stays_small() -> None:
    doc = index()
    specs = list_scenarios()
    assert len(specs) == 30
    assert doc["rate"] == RATE and doc["epoch_ns"] == EPOCH_NS
    assert doc["topics"] == INPUTS
    names = [e["name"] for e in doc["bags"]]
    assert names == [s.name for s in specs]
    n = int(200 * RATE) + 1
    for entry, spec in zip(doc["bags"], specs):
        assert (THESIS / spec.name / "metadata.yaml").is_file()
        assert entry["case"] == spec.case and entry["test"] == spec.test and entry["title"] == spec.title
        assert entry["example"] == spec.example and entry["surface"] == spec.surface and entry["vv"] == spec.vv
        assert entry["configurations"] == {"start": f"Conf_{spec.conf_start}", "end": f"Conf_{spec.conf_end}"}
        assert entry["duration"] == 200.0 and entry["rate"] == RATE
        assert entry["messages"] == {topic: n for topic in INPUTS}
        assert metadata(THESIS / spec.name)["message_count"] == 3 * n
    # chapter 5's examples: Ex.1 = case 4 ... Ex.6 = case 10
    examples = {e["case"]: e["example"] for e in doc["bags"]}
    assert examples == {1: None, 2: None, 3: None, 4: 1, 5: None, 6: 2, 7: 3, 8: 4, 9: 5, 10: 6}
    size = sum(p.stat().st_size for p in THESIS.rglob("*") if p.is_file())
    assert size < 30e6, f"bags/thesis is {size / 1e6:.1f} MB"


@pytest.mark.parametrize("name", ["case04_test3", "case06_test2"])
def test_bag_holds_the_scenario_series(name: str) -> None:
    """Every value in the bag is the scenario's, sample by sample, in the documented fields."""
    spec = get_scenario(int(name[4:6]), int(name[-1]))
    series = generate(spec, load_params(), RATE)
    trees = rosbags_trees(THESIS / name)
    assert set(trees) == set(INPUTS)
    n = len(series.t)
    stamps = EPOCH_NS + np.round(series.t * 1e9).astype(np.int64)
    for topic, items in trees.items():
        assert len(items) == n, topic
        for k, (logtime, tree) in enumerate(items):
            ns = tree["header"]["stamp"]["sec"] * 10**9 + tree["header"]["stamp"]["nanosec"]
            assert ns == logtime == stamps[k], (topic, k)
    def close(got: Any, want: np.ndarray, what: str) -> None:
        """Every sample's values (one row per message) within the tolerance, like
        np.testing.assert_allclose, naming the first sample that differs. The bag holds the
        series' float64 values; a regeneration with a refactored model may differ in the last
        bits, hence the tolerance. (One comparison per field: 32 000 assert_allclose calls took
        most of this test's time.)"""
        got = np.asarray(got, dtype=float)
        assert got.shape == want.shape, (what, got.shape, want.shape)
        bad = ~np.isclose(got, want, atol=1e-9, rtol=1e-12, equal_nan=True).reshape(len(got), -1).all(axis=1)
        first = int(np.argmax(bad))
        assert not bad.any(), f"{what} {first}: {got[first]} != {want[first]}"

    imu = [tree for _, tree in trees["/imu/data"]]
    terrain = [tree for _, tree in trees["/terrain"]]
    js = [tree for _, tree in trees["/joint_states"]]
    for key, series_key in (("orientation", "imu_orientation"), ("angular_velocity", "imu_angular_velocity"),
                            ("linear_acceleration", "imu_linear_acceleration")):
        axes = "xyzw" if key == "orientation" else "xyz"
        close([[m[key][c] for c in axes] for m in imu], getattr(series, series_key), key)
    for key in ("ground_height", "slope_longitudinal", "slope_lateral"):
        close([m[key] for m in terrain], getattr(series, key), key)
    close([m["position"] for m in js], series.joint_position, "position")
    close([m["velocity"] for m in js], series.joint_velocity, "velocity")
    covariances = {key: np.diag([var] * 3).reshape(9).tolist() for key, var in (
        ("orientation_covariance", 1e-6), ("angular_velocity_covariance", 1e-8),
        ("linear_acceleration_covariance", 1e-6))}
    for k in range(n):
        assert imu[k]["header"]["frame_id"] == "base_link", k
        for key, expected in covariances.items():
            assert imu[k][key] == expected, (key, k)
        assert terrain[k]["header"]["frame_id"] == "odom", k
        assert terrain[k]["contact_hint"] == series.contact_hint[k].tolist(), k
        assert js[k]["header"]["frame_id"] == "", k
        assert js[k]["name"] == list(JOINTS), k
        assert js[k]["effort"] == [], k
    if name == "case06_test2":
        # Touch 1011: the thesis's right rear wheel, physically the LEFT rear (frames.py), is
        # known to be off the ground
        assert trees["/terrain"][0][1]["contact_hint"] == [1, 1, 1, 2]


def test_metadata_qos_compression_and_order() -> None:
    bag = THESIS / "case04_test3"
    info = metadata(bag)
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["starting_time"]["nanoseconds_since_epoch"] == EPOCH_NS
    assert info["duration"]["nanoseconds"] == 200 * 10**9
    by_topic = {t["topic_metadata"]["name"]: t["topic_metadata"] for t in info["topics_with_message_count"]}
    assert {k: v["type"] for k, v in by_topic.items()} == INPUTS
    for meta in by_topic.values():
        (qos,) = meta["offered_qos_profiles"]
        assert (qos["reliability"], qos["durability"], qos["history"], qos["depth"]) == \
            ("reliable", "volatile", "keep_last", 100)
        assert meta["type_description_hash"].startswith("RIHS01_")
    # zstd-compressed MCAP chunks (storage-level compression: no bag-level compression listed)
    assert info["compression_mode"] == "" and info["compression_format"] == ""
    from mcap.reader import make_reader

    with mcap_file(bag).open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.chunk_indexes
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    for channel in summary.channels.values():
        assert "reliability: reliable" in channel.metadata["offered_qos_profiles"]
    # order in the file within each time step: imu, terrain, joint_states
    with mcap_file(bag).open("rb") as stream:
        order = [(m.log_time, ch.topic) for _s, ch, m in make_reader(stream).iter_messages(log_time_order=False)]
    assert order[:6] == [(EPOCH_NS, "/imu/data"), (EPOCH_NS, "/terrain"), (EPOCH_NS, "/joint_states"),
                         (EPOCH_NS + 50_000_000, "/imu/data"), (EPOCH_NS + 50_000_000, "/terrain"),
                         (EPOCH_NS + 50_000_000, "/joint_states")]
    assert [t for t, _ in order] == sorted(t for t, _ in order)


def test_independent_mcap_reader_decodes_the_same_values() -> None:
    for name in ("case04_test3", "case10_test1"):
        bag = THESIS / name
        expected = rosbags_trees(bag)
        got, channels = mcap_trees(bag)
        assert set(got) == set(expected)
        for topic in expected:
            assert channels[topic].message_encoding == "cdr"
            assert len(got[topic]) == len(expected[topic])
            for (t1, e), (t2, a) in zip(expected[topic], got[topic]):
                assert t1 == t2 and e == a, f"{name} {topic} at {t1}"


def test_regenerated_bags_equal_the_committed_ones(tmp_path: Path) -> None:
    """Regenerate a bag with the CLI (Example 1's, with its loss of contact): the same messages as
    the committed one (values to 1e-9, everything else exactly: a model refactoring may move the
    last bit of a float) and the same index entry; two runs of the generator give identical
    content, bit for bit."""
    names = ["case04_test3"]
    args = ["scenarios", "--out", tmp_path / "again"]
    for name in names:
        args += ["--only", name]
    result = cli_in_process(args)
    assert result.returncode == 0, result.stderr
    assert "wrote 1 bag" in result.stdout
    committed = index()
    regenerated = __import__("yaml").safe_load((tmp_path / "again" / "index.yaml").read_text())
    assert regenerated["bags"] == [e for e in committed["bags"] if e["name"] in names]
    for name in names:
        fresh, old = rosbags_trees(tmp_path / "again" / name), rosbags_trees(THESIS / name)
        assert [t for t, _ in fresh["/joint_states"]] == [t for t, _ in old["/joint_states"]]
        assert_bags_close(old, fresh, tol=1e-9)
        m1, m2 = metadata(tmp_path / "again" / name), metadata(THESIS / name)
        assert m1 == m2
    # deterministic: a second run gives the same decoded content exactly
    second = cli_in_process(["scenarios", "--out", tmp_path / "second", "--only", names[0]])
    assert second.returncode == 0, second.stderr
    assert rosbags_trees(tmp_path / "second" / names[0]) == rosbags_trees(tmp_path / "again" / names[0])
    # no temporary folder left next to the outputs
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again", "second"]


def test_scenarios_cli_slices_keep_the_clock_and_never_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "slice"
    result = cli_in_process(["scenarios", "--out", out, "--only", "case09_test1", "--start", "50", "--end", "52",
                             "--rate", "10"])
    assert result.returncode == 0, result.stderr
    trees = rosbags_trees(out / "case09_test1")
    stamps = [t for t, _ in trees["/joint_states"]]
    assert stamps == [EPOCH_NS + k * 100_000_000 for k in range(500, 521)]
    entry = __import__("yaml").safe_load((out / "index.yaml").read_text())["bags"][0]
    assert (entry["start_time"], entry["end_time"], entry["duration"], entry["rate"]) == (50.0, 52.0, 2.0, 10.0)
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    again = cli_in_process(["scenarios", "--out", out, "--only", "case09_test1"])
    assert again.returncode != 0
    assert str(out) in again.stderr and "exists" in again.stderr
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before
    bad = cli_in_process(["scenarios", "--out", tmp_path / "x", "--only", "case99_test1"])
    assert bad.returncode != 0 and "case99_test1" in bad.stderr
    assert not (tmp_path / "x").exists()


# --- the reader: good and bad bags ---------------------------------------------------------------
def test_read_inputs_gives_pipeline_messages_in_stamp_order() -> None:
    inputs = bagio.read_inputs(THESIS / "case04_test3")
    assert inputs.counts == {"imu": 4001, "terrain": 4001, "joint_states": 4001}
    msgs = inputs.pipeline_messages()
    assert [m[0] for m in msgs[:6]] == ["imu", "terrain", "joint_states"] * 2
    assert msgs[0][1] == EPOCH_NS and msgs[3][1] == EPOCH_NS + 50_000_000   # header stamps, int ns
    assert set(msgs[2][2]) == {"names", "position", "velocity"}
    assert set(msgs[0][2]) == {"orientation_xyzw", "orientation_covariance0", "angular_velocity_body",
                               "linear_acceleration_body"}
    assert inputs.joint_stamps_ns()[:2] == [EPOCH_NS, EPOCH_NS + 50_000_000]
    assert len(inputs.steps()) == 4001 and all(len(s) == 3 for s in inputs.steps())


@pytest.fixture
def small_bag(tmp_path: Path) -> Path:
    """A 2 s slice of Example 1 at 10 Hz (written by the package, broken by the tests)."""
    from rover_stability.bag.thesis_bags import generate_bags

    generate_bags(tmp_path / "src", rate_hz=10.0, names=["case04_test3"], start=0.0, end=2.0)
    return tmp_path / "src" / "case04_test3"


def _error(path: Path) -> str:
    with pytest.raises(bagio.BagError) as info:
        bagio.read_inputs(path)
    return str(info.value)


def test_truncated_and_corrupted_bags_name_the_file(small_bag: Path, tmp_path: Path) -> None:
    truncated = copy_bag(small_bag, tmp_path / "truncated")
    truncate(truncated)
    msg = _error(truncated)
    assert str(truncated) in msg and "truncated.mcap" not in msg and "case04_test3.mcap" in msg
    corrupted = copy_bag(small_bag, tmp_path / "corrupted")
    corrupt(corrupted, 0.2, 3000)
    msg = _error(corrupted)
    assert str(corrupted) in msg and "case04_test3.mcap" in msg
    assert "/joint_states" in msg or "cannot open" in msg


def test_missing_topic_unknown_type_and_not_a_bag(small_bag: Path, tmp_path: Path) -> None:
    no_imu = write_bag_without(small_bag, tmp_path / "no_imu", drop_topic="/imu/data")
    msg = _error(no_imu)
    assert str(no_imu) in msg and "/imu/data" in msg and "sensor_msgs/msg/Imu" in msg
    # the IMU is optional when the caller says so
    inputs = bagio.read_inputs(no_imu, required=("joint_states", "terrain"))
    assert inputs.counts["imu"] == 0 and inputs.counts["joint_states"] == 21
    unknown = write_bag_without(small_bag, tmp_path / "unknown", rename_type=("/terrain", "my_msgs/msg/Ground"))
    msg = _error(unknown)
    assert str(unknown) in msg and "/terrain" in msg and "my_msgs/msg/Ground" in msg and "unknown" in msg
    msg = _error(tmp_path / "nothing")
    assert str(tmp_path / "nothing") in msg
    (tmp_path / "empty").mkdir()
    assert "metadata.yaml" in _error(tmp_path / "empty")


def test_staged_output_never_leaves_a_half_written_directory(tmp_path: Path) -> None:
    final = tmp_path / "out"
    with pytest.raises(RuntimeError):
        with bagio.StagedOutput(final) as staged:
            staged.staging.mkdir()
            (staged.staging / "half").write_text("x")
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    with bagio.StagedOutput(final) as staged:
        staged.staging.mkdir()
        (staged.staging / "whole").write_text("x")
        staged.commit()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"] and (final / "whole").is_file()
    with pytest.raises(bagio.BagError, match="exists"):
        bagio.StagedOutput(final)
    with bagio.StagedOutput(final, replace=True) as staged:            # replace: swapped, the old removed
        staged.staging.mkdir()
        (staged.staging / "new").write_text("y")
        assert (final / "whole").is_file()
        staged.commit()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"] and sorted(p.name for p in final.iterdir()) == ["new"]
