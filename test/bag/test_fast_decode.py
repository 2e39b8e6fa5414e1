"""bag.fast_decode / bag_io.read_input_arrays: the column-wise decode of the input topics equals
rosbags' generic deserializer field by field, on every thesis bag and on irregular bags
(changing frame ids and joint-name lists, ragged and empty sequences, NaN values, uncompressed
chunks, several layouts in one topic), and bad bags give read_inputs' errors.

The reference is rosbags' Reader + deserialize_cdr, called here directly (not through bag_io).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bag_helpers import copy_bag, corrupt, truncate
from conftest import REPO_ROOT

from rover_stability.bag import bag_io, fast_decode
from rover_stability.bag.typestore import typestore
from rover_stability.pipeline.input_kernel import IMU_RAW_COLUMNS
from rover_stability.pipeline.input_stage import imu_row, terrain_row

THESIS = REPO_ROOT / "bags" / "thesis"
BAGS = sorted(p for p in THESIS.iterdir() if (p / "metadata.yaml").is_file())
#: In the default run (flat ground, Example 1, the last case); the other 27 are marked exhaustive.
REPRESENTATIVE = ("case01_test1", "case04_test3", "case10_test3")
BAG_PARAMS = [pytest.param(b, id=b.name, marks=() if b.name in REPRESENTATIVE else pytest.mark.exhaustive)
              for b in BAGS]


def _value(msg: Any, path: str) -> Any:
    return fast_decode._tree_value(msg, path)


def reference(bag: Path) -> dict[str, list[Any]]:
    """topic -> rosbags messages, sorted by header stamp (stable), read with rosbags only."""
    from rosbags.rosbag2 import Reader

    store = typestore()
    out: dict[str, list[Any]] = {}
    with Reader(bag) as reader:
        for conn, _t, raw in reader.messages():
            out.setdefault(conn.topic, []).append(store.deserialize_cdr(raw, conn.msgtype))
    for msgs in out.values():
        msgs.sort(key=lambda m: int(m.header.stamp.sec) * 10**9 + int(m.header.stamp.nanosec))
    return out


def assert_columns_equal(decoded: Any, msgs: list[Any]) -> None:
    """Every column of a DecodedTopic against the rosbags messages: same values, bit for bit
    (NaN where rosbags has NaN), sequence counts, strings."""
    assert len(decoded) == len(msgs)
    assert decoded.columns, "no columns"
    for path, col in decoded.columns.items():
        expected = [_value(m, path) for m in msgs]
        if col.dtype == object:
            got = [v if isinstance(v, str) else tuple(v) for v in col]
            want = [v if isinstance(v, str) else tuple(v) for v in expected]
            assert got == want, path
        elif path in decoded.counts:
            counts = decoded.counts[path]
            assert counts.tolist() == [len(v) for v in expected], path
            for i, v in enumerate(expected):
                row = col[i, :counts[i]]
                np.testing.assert_array_equal(row, np.asarray(v), err_msg=f"{path}[{i}]")
                assert np.all(np.isnan(col[i, counts[i]:])), f"{path}[{i}] padding"
        else:
            want = np.array([np.asarray(v) for v in expected])
            assert col.shape == want.shape, path
            # exact: the same float64 bits (NaN compares equal to NaN at the same place)
            np.testing.assert_array_equal(col, want.astype(col.dtype), err_msg=path)


@pytest.mark.parametrize("bag", BAG_PARAMS)
def test_decode_equals_rosbags_on_every_thesis_bag(bag: Path) -> None:
    arrays = bag_io.read_input_arrays(bag)
    ref = reference(bag)
    assert arrays.fallback == 0  # the column-wise path decoded every message
    assert arrays.counts == {k: len(ref[bag_io.INPUT_TOPICS[k][0]]) for k in bag_io.STEP_ORDER}
    for kind, (topic, msgtype) in bag_io.INPUT_TOPICS.items():
        decoded = arrays.arrays[kind]
        assert decoded.msgtype == msgtype
        assert_columns_equal(decoded, ref[topic])
        stamps = [int(m.header.stamp.sec) * 10**9 + int(m.header.stamp.nanosec) for m in ref[topic]]
        assert arrays.stamp_ns[kind].tolist() == stamps


def test_pipeline_messages_equal_read_inputs() -> None:
    """The payloads built from the columns equal those of the rosbags messages (same order,
    stamps, names and values), so the cycle-by-cycle path may run on either."""
    bag = THESIS / "case04_test3"
    fast = bag_io.read_input_arrays(bag).pipeline_messages()
    slow = bag_io.read_inputs(bag).pipeline_messages()
    assert len(fast) == len(slow)
    for (k1, s1, p1), (k2, s2, p2) in zip(fast, slow):
        assert (k1, s1) == (k2, s2)
        assert p1.keys() == p2.keys()
        for key in p1:
            if key == "names":
                assert p1[key] == p2[key]
            else:
                np.testing.assert_array_equal(np.asarray(p1[key]), np.asarray(p2[key]))


def _irregular_bag(path: Path, compress: bool) -> None:
    """Input topics with several layouts: frame ids and joint-name lists that change, ragged
    and empty sequences, NaN values, an extra joint, a stamp out of order."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    store = typestore()
    T = store.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    rng = np.random.default_rng(5)
    names = [f"joint_{i}" for i in range(12)]
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compress:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        conns = {k: writer.add_connection(t, m, typestore=store) for k, (t, m) in bag_io.INPUT_TOPICS.items()}
        for k in range(300):
            ns = 1_700_000_000 * 10**9 + (k * 10_000_000 if k != 150 else 149 * 10_000_000 - 5)
            sec, nsec = divmod(ns, 10**9)
            frame = ["", "base_link", "a_much_longer_frame_name"][k % 3]
            header = Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=frame)
            n = 12 + (k % 4 == 0)
            js_names = (names[::-1] if k % 5 == 0 else names) + (["extra"] if n == 13 else [])
            vel = rng.normal(size=n) if k % 7 else np.zeros(0)
            pos = rng.normal(size=n)
            if k % 11 == 0:
                pos[3] = np.nan
            js = T["sensor_msgs/msg/JointState"](header=header, name=js_names, position=pos, velocity=vel,
                                                 effort=rng.normal(size=k % 3))
            q = rng.normal(size=4)
            imu = T["sensor_msgs/msg/Imu"](
                header=header,
                orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
                orientation_covariance=rng.normal(size=9),
                angular_velocity=T["geometry_msgs/msg/Vector3"](x=1.0, y=np.nan if k == 7 else 2.0, z=3.0),
                angular_velocity_covariance=rng.normal(size=9),
                linear_acceleration=T["geometry_msgs/msg/Vector3"](x=-1.0, y=0.5, z=9.0),
                linear_acceleration_covariance=rng.normal(size=9))
            terrain = T["rover_stability_msgs/msg/TerrainContact"](
                header=header, ground_height=rng.normal(size=4), slope_longitudinal=rng.normal(size=4),
                slope_lateral=rng.normal(size=4), contact_hint=np.array([k % 3, 0, 1, 2], dtype=np.uint8))
            for key, msg in (("imu", imu), ("terrain", terrain), ("joint_states", js)):
                writer.write(conns[key], ns, store.serialize_cdr(msg, bag_io.INPUT_TOPICS[key][1]))


@pytest.mark.parametrize("compress", [True, False], ids=["zstd", "uncompressed"])
def test_irregular_layouts_equal_rosbags(tmp_path: Path, compress: bool) -> None:
    bag = tmp_path / "irregular"
    _irregular_bag(bag, compress)
    arrays = bag_io.read_input_arrays(bag)
    ref = reference(bag)
    for kind, (topic, _msgtype) in bag_io.INPUT_TOPICS.items():
        assert_columns_equal(arrays.arrays[kind], ref[topic])
    js = arrays.arrays["joint_states"]
    assert set(js.counts["position"].tolist()) == {12, 13}
    assert 0 in set(js.counts["velocity"].tolist())
    assert arrays.fallback == 0


def test_few_templates_fall_back_to_rosbags(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """More layouts than MAX_TEMPLATES: the rest is decoded by rosbags, with the same values."""
    bag = tmp_path / "irregular"
    _irregular_bag(bag, True)
    monkeypatch.setattr(fast_decode, "MAX_TEMPLATES", 1)
    arrays = bag_io.read_input_arrays(bag)
    assert arrays.fallback > 0
    ref = reference(bag)
    for kind, (topic, _msgtype) in bag_io.INPUT_TOPICS.items():
        assert_columns_equal(arrays.arrays[kind], ref[topic])


@pytest.mark.parametrize("damage", ["truncate", "corrupt"])
def test_bad_bags_give_read_inputs_errors(tmp_path: Path, damage: str) -> None:
    bag = copy_bag(THESIS / "case01_test1", tmp_path / "bad")
    (truncate if damage == "truncate" else corrupt)(bag)
    with pytest.raises(bag_io.BagError) as slow:
        bag_io.read_inputs(bag)
    with pytest.raises(bag_io.BagError) as fast:
        bag_io.read_input_arrays(bag)
    assert str(fast.value) == str(slow.value)


def _stream_decoded(bag: Path) -> dict[str, Any]:
    """topic -> the bag's payloads decoded one at a time by fast_decode.StreamDecoder (one
    decoder per topic, the node's raw subscriptions' path), joined into one DecodedTopic and
    sorted by header stamp as reference() sorts."""
    from rosbags.rosbag2 import Reader

    store = typestore()
    decoders: dict[str, fast_decode.StreamDecoder] = {}
    rows: dict[str, list[Any]] = {}
    with Reader(bag) as reader:
        for conn, t, raw in reader.messages():
            dec = decoders.setdefault(conn.topic, fast_decode.StreamDecoder(conn.topic, conn.msgtype, store))
            rows.setdefault(conn.topic, []).append(dec.decode(bytes(raw), t))
    out = {}
    for topic, parts in rows.items():
        joined = fast_decode.concatenate(parts)
        out[topic] = joined.take(np.argsort(joined.stamp_ns, kind="stable"))
    return out


def test_stream_decoder_equals_evaluates_decode_on_a_thesis_bag() -> None:
    """The node's decode (StreamDecoder: one payload at a time) gives, for every message of a
    thesis bag, the row evaluate's column decode (read_input_arrays) has: the same columns,
    dtypes, counts and bits."""
    bag = THESIS / "case04_test3"
    arrays = bag_io.read_input_arrays(bag)
    store = typestore()
    raw = fast_decode.read_raw(next(bag.glob("*.mcap")))
    for kind, (topic, msgtype) in bag_io.INPUT_TOPICS.items():
        dec = fast_decode.StreamDecoder(topic, msgtype, store)
        ch = raw[topic]
        one = fast_decode.concatenate([dec.decode(ch.payload(i)) for i in range(len(ch))])
        one = one.take(np.argsort(one.stamp_ns, kind="stable"))
        whole = arrays.arrays[kind]
        assert len(one) == len(whole) == 4001 and one.fallback == 0
        assert one.columns.keys() == whole.columns.keys() and one.counts.keys() == whole.counts.keys()
        for path, col in whole.columns.items():
            assert one.columns[path].dtype == col.dtype and one.columns[path].shape == col.shape, path
            if col.dtype == object:
                assert one.columns[path].tolist() == col.tolist(), path
            else:
                np.testing.assert_array_equal(one.columns[path], col, err_msg=path)
        for path, counts in whole.counts.items():
            np.testing.assert_array_equal(one.counts[path], counts, err_msg=path)


@pytest.mark.parametrize("one_template", [False, True], ids=["templates", "one_template_per_length"])
def test_stream_decoder_equals_rosbags_on_irregular_layouts(one_template: bool, tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """StreamDecoder gives rosbags' values for every message of the irregular bag (changing
    frame ids and joint lists, ragged and empty sequences, NaN), also with one template per
    length (the other layouts through decode_topic and rosbags)."""
    bag = tmp_path / "irregular"
    _irregular_bag(bag, True)
    calls = []
    whole = fast_decode.decode_topic

    def counted(*args: Any) -> Any:
        calls.append(1)
        return whole(*args)

    monkeypatch.setattr(fast_decode, "decode_topic", counted)
    if one_template:
        monkeypatch.setattr(fast_decode, "MAX_TEMPLATES", 1)
    decoded = _stream_decoded(bag)
    ref = reference(bag)
    assert set(decoded) == set(ref)
    for topic, msgs in ref.items():
        assert_columns_equal(decoded[topic], msgs)
    # with templates every payload is read at a kept template's offsets; with one per length
    # the other layouts go through decode_topic
    assert (len(calls) > 0) == one_template


def test_stream_decoder_payloads_equal_payload_of(tmp_path: Path) -> None:
    """bag_io.column_payloads of a stream-decoded message equals payload_of of the rosbags message
    (the pipeline gets the same payload from the node's bytes as from a decoded message), and
    bag_io.imu_raw_rows / terrain_rows_of the rows input_stage.imu_row / terrain_row make of it."""
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "irregular"
    _irregular_bag(bag, False)
    store = typestore()
    kinds = {topic: kind for kind, (topic, _) in bag_io.INPUT_TOPICS.items()}
    decoders = {topic: fast_decode.StreamDecoder(topic, msgtype, store)
                for topic, msgtype in bag_io.INPUT_TOPICS.values()}
    n = n_imu = n_terrain = 0
    with Reader(bag) as reader:
        for conn, _t, raw in reader.messages():
            kind = kinds[conn.topic]
            decoded = decoders[conn.topic].decode(bytes(raw))
            got, = bag_io.column_payloads(kind, decoded)
            want = bag_io.payload_of(kind, store.deserialize_cdr(raw, conn.msgtype))
            if kind == "imu":                  # the node's IMU row (on_imu_raw) is imu_row's of the payload
                row = np.full(IMU_RAW_COLUMNS, -1.0)
                assert imu_row(**want, row=row) is None
                np.testing.assert_array_equal(bag_io.imu_raw_rows(decoded), row[None, :])
                n_imu += 1
            elif kind == "terrain":            # and its terrain rows (on_terrain_rows) terrain_row's
                rows = np.full((4, 4), -1.0)
                assert terrain_row(**want, row=rows) is None
                np.testing.assert_array_equal(bag_io.terrain_rows_of(decoded), rows[None])
                n_terrain += 1
            assert got.keys() == want.keys()
            for key, value in want.items():
                if key == "names":
                    assert got[key] == list(value)
                else:
                    np.testing.assert_array_equal(np.asarray(got[key]), np.asarray(value), err_msg=key)
            n += 1
    assert n == 900 and n_imu > 0 and n_terrain > 0


def test_stream_decoder_columns_are_contiguous_aligned_and_their_own() -> None:
    """Every numeric column StreamDecoder gives for a kept template (the node's every message) is
    C-contiguous, aligned and writable, and writing into one changes no other column nor the
    next message's: the columns are views of one copy per run of fields, and a compiled stage
    taking them sees the array type it was compiled for (no recompilation in the node)."""
    bag = THESIS / "case04_test3"
    store = typestore()
    raw = fast_decode.read_raw(next(bag.glob("*.mcap")))
    for kind, (topic, msgtype) in bag_io.INPUT_TOPICS.items():
        dec = fast_decode.StreamDecoder(topic, msgtype, store)
        ch = raw[topic]
        dec.decode(ch.payload(0))                          # the template is made and kept
        first, second = dec.decode(ch.payload(1)), dec.decode(ch.payload(2))
        numeric = {p: c for p, c in first.columns.items() if c.dtype != object}
        assert numeric, kind
        for path, col in numeric.items():
            assert col.flags.c_contiguous and col.flags.aligned and col.flags.writeable, (kind, path)
        before = {p: c.copy() for p, c in numeric.items()}
        kept = {p: c.copy() for p, c in second.columns.items() if c.dtype != object}
        for path, col in numeric.items():
            col[...] = 0 if col.dtype.kind in "iu" else -1.0
            for other, value in before.items():
                if other != path:
                    np.testing.assert_array_equal(numeric[other], value, err_msg=f"{kind}: {path} -> {other}")
            before[path] = col.copy()
        for path, value in kept.items():
            np.testing.assert_array_equal(second.columns[path], value, err_msg=f"{kind}: {path}")
