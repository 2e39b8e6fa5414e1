"""bag/recorder.py's recording written into OUT from the start, and bag/reindex.py's recovery of
one whose writer died (``rover-stability reindex OUT``), without DDS: the recorder is fed
serialized messages of every recorded topic (msg_values' sample values, the types of
results.messages.RECORDED_TOPICS), its MCAP file is cut where a killed writer would leave it
(inside the chunk being written, inside the message indexes after a chunk, right after a chunk),
and the reindexed bag must hold exactly the messages of the complete chunks, read back by rosbags'
AnyReader and Reader and by the ``mcap`` package's indexed reader (an independent reader), with
the metadata.yaml rosbags' Writer writes for the same topics. The replay test
(test/tools/test_replay.py) kills a real recording.
"""
from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import msg_values
import numpy as np
import pytest
import yaml
from bag_helpers import cli_in_process, max_difference, messages_in_stream

from rover_stability.bag.bag_io import BagError
from rover_stability.bag.recorder import STATUS_KEY, IncrementalRecorder, LogTime
from rover_stability.bag.reindex import reindex, scan_mcap
from rover_stability.bag.typestore import typestore
from rover_stability.results import messages as outputs
from rover_stability.results.qos import output_qos, to_rosbags

T0 = 1_700_000_000 * 10**9
STEPS = 30
FLUSH_EVERY = 6          # steps per chunk
STEP_NS = 50_000_000
DIAGNOSTICS = outputs.NODE_OWN_TOPICS["diagnostics"][0]
MARKERS = outputs.NODE_OWN_TOPICS["markers"][0]


def _with_stamp(tree: Any, sec: int, nanosec: int) -> None:
    """Every header stamp in the tree set to (sec, nanosec)."""
    if isinstance(tree, dict):
        if "stamp" in tree and isinstance(tree["stamp"], dict) and "nanosec" in tree["stamp"]:
            tree["stamp"] = {"sec": sec, "nanosec": nanosec}
        for value in tree.values():
            _with_stamp(value, sec, nanosec)
    elif isinstance(tree, list):
        for item in tree:
            _with_stamp(item, sec, nanosec)


def _messages() -> list[tuple[str, str, int, bytes, dict[str, Any]]]:
    """(topic, type, stamp ns, CDR, tree) of STEPS cycles of every recorded topic; /diagnostics
    stamped on another clock (as the node's wall clock)."""
    store = typestore()
    out = []
    for k in range(STEPS):
        ns = T0 + k * STEP_NS
        for topic, msgtype in outputs.RECORDED_TOPICS.values():
            tree = msg_values.sample_tree(store, msgtype, seed=k)
            stamp = ns + 10**17 if topic == DIAGNOSTICS else ns
            _with_stamp(tree, stamp // 10**9, stamp % 10**9)
            for status in tree.get("status", []):   # DiagnosticStatus.level is a byte: OK..STALE
                status["level"] = k % 4
            data = bytes(store.serialize_cdr(msg_values.to_rosbags(store, msgtype, tree), msgtype))
            out.append((topic, msgtype, ns, data, tree))
    return out


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A closed recording, its file size after each flush (a killed writer's file is a prefix
    of the closed one: the recorder only appends), and the messages per flush."""
    root = tmp_path_factory.mktemp("reindex")
    out = root / "rec"
    msgs = _messages()
    qos = [to_rosbags(output_qos(10))]
    recorder = IncrementalRecorder(out, flush_interval=1e9, start_ns=T0, custom_data={"k": "v"})
    assert out.is_dir() and recorder.mcap.is_file() and not (out / "metadata.yaml").exists()
    for topic, msgtype in outputs.RECORDED_TOPICS.values():
        recorder.add_topic(topic, msgtype, qos,
                           log_time=LogTime.RECORDING if topic == DIAGNOSTICS else None)
    sizes, flushed = [], []
    per_step = len(outputs.RECORDED_TOPICS)
    for i, (topic, _, ns, data, _) in enumerate(msgs):
        logtime = recorder.write(topic, data)
        assert logtime == ns  # header, first marker's header, the newest log time (diagnostics)
        if (i + 1) % (per_step * FLUSH_EVERY) == 0:
            recorder.flush()
            sizes.append(recorder.mcap.stat().st_size)
            flushed.append(i + 1)
    pending = recorder.mcap.stat().st_size
    recorder.close("complete")
    return {"bag": out, "msgs": msgs, "sizes": sizes, "flushed": flushed, "pending": pending,
            "metadata": yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]}


def _cut(recording: dict[str, Any], dst: Path, size: int) -> Path:
    """The recording as a writer killed after writing `size` bytes leaves it."""
    dst.mkdir()
    data = (recording["bag"] / "rec.mcap").read_bytes()
    (dst / f"{dst.name}.mcap").write_bytes(data[:size])
    return dst


def _read_anyreader(bag: Path) -> list[tuple[str, int, dict[str, Any]]]:
    from rosbags.highlevel import AnyReader

    store = typestore()
    with AnyReader([bag], default_typestore=store) as reader:
        return [(c.topic, t, msg_values.to_tree(store, c.msgtype, reader.deserialize(raw, c.msgtype)))
                for c, t, raw in reader.messages()]


def _read_mcap_indexed(bag: Path) -> list[tuple[str, int]]:
    """(topic, log time) through the mcap package's summary (chunk indexes, message indexes)."""
    from mcap.reader import make_reader

    with (bag / f"{bag.name}.mcap").open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None  # an indexed file, not a stream
        assert len(summary.chunk_indexes) == summary.statistics.chunk_count
        return [(ch.topic, m.log_time) for _, ch, m in reader.iter_messages(log_time_order=False)]


def _assert_holds(bag: Path, expected: list[tuple[str, str, int, bytes, dict[str, Any]]]) -> None:
    got = _read_anyreader(bag)
    assert len(got) == len(expected)
    for (topic, _, ns, _, tree), (gtopic, gns, gtree) in zip(expected, got):
        assert (gtopic, gns) == (topic, ns)
        d, where = max_difference(tree, gtree)
        assert d == 0.0, (topic, where)
    assert sorted(_read_mcap_indexed(bag)) == sorted((t, ns) for t, _, ns, _, _ in expected)


def test_a_recording_is_written_into_out_and_closed_with_rosbags_metadata(recording: dict[str, Any]) -> None:
    info = recording["metadata"]
    assert info["custom_data"] == {"k": "v", STATUS_KEY: "complete"}
    assert [t["topic_metadata"]["name"] for t in info["topics_with_message_count"]] == \
        [topic for topic, _ in outputs.RECORDED_TOPICS.values()]
    assert {t["message_count"] for t in info["topics_with_message_count"]} == {STEPS}
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0
    assert info["duration"]["nanoseconds"] == (STEPS - 1) * STEP_NS   # /diagnostics on the bag's clock
    _assert_holds(recording["bag"], recording["msgs"])


@pytest.mark.parametrize("where", ["mid_chunk", "mid_index", "after_chunk", "header_only"])
def test_reindex_recovers_a_killed_recording_up_to_its_last_complete_chunk(
        recording: dict[str, Any], tmp_path: Path, where: str) -> None:
    sizes, flushed = recording["sizes"], recording["flushed"]
    k = 2  # killed after the third flush, while writing the fourth chunk
    data = (recording["bag"] / "rec.mcap").read_bytes()
    next_chunk = sizes[k] + 9 + int.from_bytes(data[sizes[k] + 1:sizes[k] + 9], "little")
    if where == "header_only":  # killed before the first chunk: the header and a cut record
        size, keep, valid = 17 + int.from_bytes(data[9:17], "little") + 5, 0, None
    elif where == "after_chunk":
        size, keep, valid = sizes[k], flushed[k], sizes[k]
    elif where == "mid_index":  # the next chunk is whole, its message indexes cut: the chunk is kept
        size, keep, valid = next_chunk + 20, flushed[k + 1], next_chunk
    else:
        size, keep, valid = (sizes[k] + next_chunk) // 2, flushed[k], sizes[k]
    bag = _cut(recording, tmp_path / "cut", size)
    assert messages_in_stream(bag / "cut.mcap") == keep  # the mcap package's stream reader agrees
    if where != "header_only":
        from rosbags.highlevel import AnyReader

        with pytest.raises(Exception):  # noqa: B017 - what rosbags raises for it is its own business
            with AnyReader([bag / "cut.mcap"], default_typestore=typestore()):
                pass
    report = reindex(bag)
    assert report.rewritten and report.messages == keep
    assert report.dropped_bytes == (size - valid if valid is not None else 5)
    _assert_holds(bag, recording["msgs"][:keep])
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    full = recording["metadata"]
    assert info["custom_data"][STATUS_KEY].startswith("recovered by reindex")
    assert info["relative_file_paths"] == ["cut.mcap"] and info["version"] == 9
    per_topic = keep // len(outputs.RECORDED_TOPICS)
    if keep:
        # the topics exactly as rosbags' Writer declared them (type, QoS, hash), with the counts kept
        for mine, theirs in zip(info["topics_with_message_count"], full["topics_with_message_count"]):
            assert mine["topic_metadata"] == theirs["topic_metadata"]
            assert mine["message_count"] == per_topic
        assert info["starting_time"] == full["starting_time"]
        assert info["duration"]["nanoseconds"] == (per_topic - 1) * STEP_NS
        assert info["message_count"] == keep
    # a second reindex finds a complete file and writes the same metadata
    again = reindex(bag)
    assert not again.rewritten and again.messages == keep
    assert yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["message_count"] \
        == info["message_count"]


def test_reindex_of_a_complete_file_without_metadata_rebuilds_rosbags_metadata(
        recording: dict[str, Any], tmp_path: Path) -> None:
    bag = tmp_path / "whole"
    shutil.copytree(recording["bag"], bag)
    (bag / "rec.mcap").rename(bag / "whole.mcap")
    (bag / "metadata.yaml").unlink()
    before = (bag / "whole.mcap").read_bytes()
    result = cli_in_process(["reindex", bag])
    assert result.returncode == 0, result.stderr
    assert "complete (summary and footer present), left as is" in result.stdout
    assert (bag / "whole.mcap").read_bytes() == before
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    expected = dict(recording["metadata"])
    expected["relative_file_paths"] = ["whole.mcap"]
    expected["files"] = [{**expected["files"][0], "path": "whole.mcap"}]
    assert info == expected  # custom data from the file's own rosbag2 record


def test_scan_stops_at_corruption_and_reindex_refuses_what_is_not_a_bag(
        recording: dict[str, Any], tmp_path: Path) -> None:
    sizes = recording["sizes"]
    bag = _cut(recording, tmp_path / "bad", recording["pending"])
    data = bytearray((bag / "bad.mcap").read_bytes())
    # the third chunk's zstd frame magic (after op, length, times, sizes, CRC, "zstd", its size):
    # it no longer decompresses, so the scan ends before it
    data[sizes[1] + 9 + 28 + 8 + 8] ^= 0xFF
    (bag / "bad.mcap").write_bytes(bytes(data))
    scan = scan_mcap(bag / "bad.mcap")
    assert len(scan.chunks) == 2 and scan.valid_end == sizes[1] and not scan.complete
    assert reindex(bag).messages == recording["flushed"][1]
    for name, content in {"empty": None, "text": b"not an mcap file at all, just text", "short": b"\x89MCAP0"}.items():
        d = tmp_path / name
        d.mkdir()
        if content is not None:
            (d / f"{name}.mcap").write_bytes(content)
        with pytest.raises(BagError, match=name):
            reindex(d)
        result = cli_in_process(["reindex", d])
        assert result.returncode == 1 and str(d) in result.stderr and "Traceback" not in result.stderr
    assert np.all(np.diff(sizes) > 0)


def test_reindex_hashes_a_type_from_the_files_own_definition(tmp_path: Path) -> None:
    """A type the project's typestore does not know (a foreign recording): its RIHS01 hash
    comes from the schema's definition text, and equals the one rosbags' Writer declared."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg("std_msgs/Header header\nfloat64 x\ngeometry_msgs/Point p", "my_pkg/msg/Foo"))
    foo, header, time_, point = (store.types[t] for t in ("my_pkg/msg/Foo", "std_msgs/msg/Header",
                                                          "builtin_interfaces/msg/Time", "geometry_msgs/msg/Point"))
    writer = Writer(tmp_path / "foo", version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection("/foo", "my_pkg/msg/Foo", typestore=store)
    for i in range(10):
        msg = foo(header=header(stamp=time_(sec=i, nanosec=0), frame_id="a"), x=float(i), p=point(x=1.0, y=2.0, z=3.0))
        writer.write(conn, i * 10**9, store.serialize_cdr(msg, "my_pkg/msg/Foo"))
    writer.storage.close_chunk()   # one complete chunk, then the writer "dies"
    writer.storage.bio.flush()
    cut = (tmp_path / "foo" / "foo.mcap").read_bytes()
    writer.close()
    declared = yaml.safe_load((tmp_path / "foo" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    bag = tmp_path / "killed"
    bag.mkdir()
    (bag / "killed.mcap").write_bytes(cut + b"\x06\x00\x01")
    assert "my_pkg/msg/Foo" not in typestore().fielddefs
    report = reindex(bag)
    assert report.counts == {"/foo": 10} and report.dropped_bytes == 3
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["topics_with_message_count"][0]["topic_metadata"] == \
        declared["topics_with_message_count"][0]["topic_metadata"]
    assert info["duration"] == declared["duration"] and info["starting_time"] == declared["starting_time"]


def test_a_pending_chunk_reaches_the_disk_when_due(tmp_path: Path) -> None:
    """flush_if_due (the replay calls it from a timer too) closes the pending chunk once the last
    flush is flush_interval old, not before: a stream reader then finds every message written."""
    import time

    msgs = [m for m in _messages() if m[0] == "/stability/margin"][:3]
    recorder = IncrementalRecorder(tmp_path / "rec", flush_interval=0.2)
    recorder.add_topic(msgs[0][0], msgs[0][1], [to_rosbags(output_qos(10))])
    for topic, _, _, data, _ in msgs:
        recorder.write(topic, data)
    recorder.flush_if_due()
    assert messages_in_stream(recorder.mcap) == 0     # still in memory
    time.sleep(0.25)
    recorder.flush_if_due()
    assert messages_in_stream(recorder.mcap) == 3
    recorder.abort()
    assert not (tmp_path / "rec").exists()
