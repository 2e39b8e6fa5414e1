"""evaluate's outputs bag written column-wise (results/message_columns.py -> bag/cdr_columns.py
-> bag/bulk_writer.py) against the per-message reference path it replaced: every output
message's fields as a dict (Evaluation.output_messages, results/messages.cycle_fields), turned
into a rosbags message (messages.to_rosbags), serialised by rosbags (Typestore.serialize_cdr) and
written by rosbags' Writer one message at a time.

* bytes: every message's CDR equals rosbags' serialisation of the reference, in the same order
  with the same log times, on thesis bags in both conventions (the batch evaluation) and on an
  irregular bag (gaps, a stale IMU, wheels hinted off the ground: 3-wheel, 2-wheel and 1-wheel
  supports, diagonal minimum edges, empty edge arrays; the acceleration envelope on; the batch
  and the per-cycle evaluation);
* the bag: metadata.yaml equal as YAML data to the rosbags Writer's, the same connections
  (types, hashes, definitions, QoS), schemas, channels and statistics; rosbags' AnyReader and
  the ``mcap`` package's indexed reader (summary, chunk indexes, CRCs) read it; the results
  table read back from it equals the CSV's;
* the serialiser on its own: random values for types with every kind of field, against rosbags.

One evaluation per bag per module (fixtures); the reference serialisation (~0.1 ms per message)
is the cost, so the default run checks every message of Example 1 and of the irregular bag and
a sample of the other bags' cycles (every cycle whose layout may change, and every 40th); all of
them under the exhaustive marker.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from bag_helpers import mcap_file, write_irregular_output_bag_inputs
from conftest import REPO_ROOT

from rover_stability.bag import bag_io
from rover_stability.bag import cdr_columns as cc
from rover_stability.bag.bulk_writer import qos_dicts, yaml_text
from rover_stability.bag.typestore import typestore
from rover_stability.results import messages as msgs
from rover_stability.results.authentication import TAIL_BYTES
from rover_stability.results.message_columns import Ragged, Strings, columns_from_cycles
from rover_stability.tools.evaluate import Evaluation, run_bag, write_outputs, write_outputs_bag

THESIS = REPO_ROOT / "bags" / "thesis"
#: (bag, convention, every message in the default run)
THESIS_CASES = [("case04_test3", "physical", True), ("case04_test3", "thesis", True),
                ("case10_test3", "physical", False), ("case07_test2", "thesis", False)]
IRREGULAR_OVERRIDES = {"acceleration_envelope": True}
SAMPLE_EVERY = 40


# --- evaluations and the reference -----------------------------------------------------------------
@pytest.fixture(scope="module")
def irregular_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("irregular") / "irregular"
    write_irregular_output_bag_inputs(path)
    return path


_EVALUATIONS: dict[Any, Evaluation] = {}
_REFERENCES: dict[Any, list[tuple[str, int, bytes]]] = {}


def evaluation(case: Any, irregular: Path | None = None) -> Evaluation:
    """One evaluation per case and module: (bag, convention) of the thesis bags, or
    ("irregular", method)."""
    if case not in _EVALUATIONS:
        if case[0] == "irregular":
            assert irregular is not None
            _EVALUATIONS[case] = run_bag(irregular, overrides=IRREGULAR_OVERRIDES, method=case[1])
        else:
            _EVALUATIONS[case] = run_bag(THESIS / case[0], convention=case[1])
    return _EVALUATIONS[case]


def reference(ev: Evaluation, cycles: set[int] | None = None) -> list[tuple[str, int, bytes]]:
    """(key, log time, CDR) of every message of the cycles (all: None) by the per-message path:
    cycle_fields -> to_rosbags -> rosbags' serialize_cdr, in publish order."""
    store = typestore()
    s = ev.settings
    out = []
    for i, (cycle, ns) in enumerate(zip(ev.cycles, ev.stamps_ns)):
        if cycles is not None and i not in cycles:
            continue
        for key, fields in msgs.cycle_fields(cycle, ns, ev.convention, s.joint_names, s["frame_id"],
                                             s.pipeline.criterion_name, sequence=i):
            msgtype = msgs.OUTPUT_TOPICS[key][1]
            out.append((key, ns, bytes(store.serialize_cdr(msgs.to_rosbags(store, msgtype, fields), msgtype))))
    return out


def columnwise(ev: Evaluation) -> list[tuple[str, int, int, bytes]]:
    """(key, cycle, log time, CDR) of every message by the column-wise path, in the bag's order
    (cycle by cycle, OUTPUT_TOPICS order within a cycle)."""
    store = typestore()
    items = []
    for rank, (key, col) in enumerate(ev.output_columns().items()):
        payloads = cc.serialize(store, msgs.OUTPUT_TOPICS[key][1], col.fields, len(col))
        items += [(int(c), rank, key, int(ns), p) for c, ns, p in zip(col.cycle, col.stamp_ns, payloads)]
    items.sort(key=lambda x: (x[0], x[1]))
    return [(key, c, ns, p) for c, _r, key, ns, p in items]


def sample(ev: Evaluation) -> set[int]:
    """Cycles where a message's layout may change (level, reason, support, edges, contact case
    differ from the cycle before), every SAMPLE_EVERY-th, and the last."""
    picked = {0, len(ev.cycles) - 1}
    prev: Any = None
    for i, c in enumerate(ev.cycles):
        o = c.output
        key = (c.level, c.reason, None if o is None else (tuple(o.support[0]), int(o.contact_case[0]),
                                                          int(o.margin_min_edge[0]), bool(o.tipping[0])))
        if key != prev or i % SAMPLE_EVERY == 0:
            picked.add(i)
        prev = key
    return picked


def _assert_same_messages(ev: Evaluation, every: bool) -> None:
    ours = columnwise(ev)
    cycles = None if every else sample(ev)
    ref = reference(ev, cycles)
    mine = [(key, ns, p) for key, c, ns, p in ours if cycles is None or c in cycles]
    assert len(mine) == len(ref)
    for i, (a, b) in enumerate(zip(mine, ref)):
        assert a[:2] == b[:2], (i, a[:2], b[:2])              # the same topic and stamp, in order
        assert a[2] == b[2], (i, a[0], a[1], a[2].hex(), b[2].hex())
    if cycles is None:                                        # the counts, every cycle's messages
        assert [key for key, *_ in ours] == [key for key, *_ in ref]


THESIS_PARAMS = [pytest.param(b, conv, every, id=f"{b}-{conv}") for b, conv, every in THESIS_CASES]
EXHAUSTIVE_PARAMS = [pytest.param(b, conv, id=f"{b}-{conv}-every", marks=pytest.mark.exhaustive)
                     for b, conv, every in THESIS_CASES if not every]


@pytest.mark.parametrize(("bag", "convention", "every"), THESIS_PARAMS)
def test_cdr_equals_rosbags_on_thesis_bags(bag: str, convention: str, every: bool) -> None:
    ev = evaluation((bag, convention))
    assert ev.method == "batch" and ev.levels()["UNKNOWN"] == 1
    _assert_same_messages(ev, every)


@pytest.mark.parametrize(("bag", "convention"), EXHAUSTIVE_PARAMS)
def test_cdr_equals_rosbags_on_every_message(bag: str, convention: str) -> None:
    _assert_same_messages(evaluation((bag, convention)), True)


@pytest.mark.parametrize("method", ["batch", "cycle"])
def test_cdr_equals_rosbags_on_irregular_inputs(method: str, irregular_bag: Path) -> None:
    ev = evaluation(("irregular", method), irregular_bag)
    assert ev.method == method
    counts = {c.output.support_count[0] for c in ev.cycles if c.output is not None}
    assert counts >= {4, 3, 2, 1}                             # quadrilateral, triangle, line, none
    assert any(c.output is not None and c.output.min_edge[0] == 255 for c in ev.cycles)   # a diagonal
    reasons = {c.reason.split(" (")[0] for c in ev.cycles if c.level == 3}
    assert "estimating joint accelerations" in reasons and any(r.startswith("imu older") for r in reasons)
    assert any(c.envelope is not None for c in ev.cycles)
    _assert_same_messages(ev, True)


def test_batch_and_cycle_columns_give_the_same_bytes(irregular_bag: Path) -> None:
    a = columnwise(evaluation(("irregular", "batch"), irregular_bag))
    b = columnwise(evaluation(("irregular", "cycle"), irregular_bag))
    assert a == b


def test_stream_encoder_equals_encode_on_a_thesis_bag() -> None:
    """cdr_columns.StreamEncoder (the node's encoder: a template per layout, made by encode)
    gives encode's bytes for every output message of Example 1 (4 001 cycles)."""
    ev = evaluation(("case04_test3", "physical"))
    store = typestore()
    for key, col in ev.output_columns().items():
        msgtype = msgs.OUTPUT_TOPICS[key][1]
        assert cc.StreamEncoder(store, msgtype).payloads(col.fields, len(col)) == \
            cc.serialize(store, msgtype, col.fields, len(col)), key


def test_node_edge_bytes_equal_rosbags_cycle_by_cycle(irregular_bag: Path) -> None:
    """What the node publishes for each cycle (its engine's messages, PipelineEngine.outputs:
    messages.cycle_values, serialized by ros/conversions.OutputEncoder.encode_values, one cycle
    at a time) equals rosbags' serialisation of the per-message reference, in publish order, on
    the irregular bag (every layout change: supports of 4 to 1 wheels, UNKNOWN cycles between
    known ones, the envelope on); so does OutputEncoder.encode of the cycle's output columns
    (an engine that gives columns)."""
    from rover_stability.results.message_columns import columns_from_cycles
    from rover_stability.ros.conversions import OutputEncoder
    from rover_stability.ros.pipeline_engine import PipelineEngine

    ev = evaluation(("irregular", "cycle"), irregular_bag)
    engine = PipelineEngine(ev.settings)
    encoder = OutputEncoder()
    frame_id = str(ev.settings["frame_id"])
    by_values, by_columns = [], []
    for cycle, ns in zip(ev.cycles, ev.stamps_ns):
        by_values += [(key, ns, payload) for key, payload in encoder.encode_values(engine.outputs([cycle]), frame_id)]
        columns = columns_from_cycles([cycle], [ns], ev.output_settings(), frame_id)
        by_columns += [(key, ns, payload) for key, payload in encoder.encode(columns)]
    ref = reference(ev)
    for published in (by_values, by_columns):
        assert [item[:2] for item in published] == [item[:2] for item in ref]
        for i, (a, b) in enumerate(zip(published, ref)):
            # the state topics' publication fields (sequence, session, code) are the node's own:
            # results/authentication.Publication writes them into these bytes just before publish
            body = len(b[2]) - (TAIL_BYTES if a[0] in msgs.STATE_KEYS else 0)
            assert len(a[2]) == len(b[2]) and a[2][:body] == b[2][:body], (i, a[0], a[1], a[2].hex(), b[2].hex())


def test_stream_encoder_refuses_what_encode_refuses() -> None:
    """A value out of its field's range or a wrong array length is encode's ValueError naming
    the field, also once the layout is known (no bytes that differ from encode's)."""
    store = typestore()
    msgtype = msgs.OUTPUT_TOPICS["normal_forces"][1]
    enc = cc.StreamEncoder(store, msgtype)
    fields = {leaf.path: leaf for leaf in enc.leaves}
    assert {"contact_case", "normal_force", "in_contact"} <= set(fields)

    def columns(case: int, forces: Any) -> dict[str, Any]:
        return {"header.stamp.sec": np.array([1]), "header.stamp.nanosec": np.array([2]),
                "header.frame_id": Strings.constant("base", 1), "normal_force": np.asarray([forces], float),
                "in_contact": np.ones((1, 4), bool), "contact_case": np.array([case]),
                "contact_case_name": Strings.constant("four wheels", 1)}

    good = columns(3, [1.0, 2.0, 3.0, 4.0])
    assert enc.payloads(good, 1) == cc.serialize(store, msgtype, good, 1)
    assert enc.payloads(columns(5, [4.0, 3.0, 2.0, 1.0]), 1) == \
        cc.serialize(store, msgtype, columns(5, [4.0, 3.0, 2.0, 1.0]), 1)   # the kept layout
    with pytest.raises(ValueError, match="contact_case"):
        enc.payloads(columns(1000, [1.0, 2.0, 3.0, 4.0]), 1)
    with pytest.raises(ValueError, match="normal_force"):
        enc.payloads(columns(3, [1.0, 2.0, 3.0]), 1)


def test_stream_encoder_refuses_bytes_of_another_size_for_a_layout() -> None:
    """A value whose length fits a kept layout but whose bytes do not (a sequence given as a 2-D
    array: its len is the layout's count, its elements twice as many) is not written over the
    template (a bytearray slice would grow the payload: a count that lies about its elements):
    the generated writer raises and the message is encode's, as a fresh encoder gives it."""
    store = typestore()
    msgtype = "sensor_msgs/msg/JointState"
    enc = cc.StreamEncoder(store, msgtype)
    assert [leaf.path for leaf in enc.leaves] == ["header.stamp.sec", "header.stamp.nanosec", "header.frame_id",
                                                  "name", "position", "velocity", "effort"]
    two = np.array([1.0, 2.0])
    enc.payload([1, 2, "base", ("a", "b"), two, two + 2.0, two + 4.0])         # the layout: 2 of each
    square = np.array([[1.0, 2.0], [3.0, 4.0]])                                  # len 2, four elements
    values = [1, 2, "base", ("a", "b"), square, two + 2.0, two + 4.0]
    payload = enc.payload(values)
    assert payload == cc.StreamEncoder(store, msgtype).payload(values)           # encode's bytes
    msg = store.deserialize_cdr(payload, msgtype)
    assert msg.position.tolist() == [1.0, 2.0, 3.0, 4.0] and msg.velocity.tolist() == [3.0, 4.0]
    assert msg.effort.tolist() == [5.0, 6.0]


# --- the bag -----------------------------------------------------------------------------------
def _reference_bag(ev: Evaluation, path: Path, source: str) -> None:
    """The outputs bag as evaluate wrote it before: rosbags' Writer, one message at a time."""
    store = typestore()
    depth = int(ev.settings["output_depth"])
    topics = [(key, topic, msgtype, msgs.offered_qos(key, depth))
              for key, (topic, msgtype) in msgs.OUTPUT_TOPICS.items()]
    custom = {"rover_stability.source_bag": source, "rover_stability.convention": ev.convention,
              "rover_stability.producer": "rover-stability evaluate"}
    with bag_io.open_writer(path) as writer:
        conns = {key: writer.add_connection(topic, msgtype, typestore=store, offered_qos_profiles=list(qos))
                 for key, topic, msgtype, qos in topics}
        for key, value in custom.items():
            writer.set_custom_data(key, value)
        for key, ns, data in reference(ev):
            writer.write(conns[key], ns, data)


def _anyreader(path: Path) -> tuple[list[Any], list[tuple[str, int, bytes]]]:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        conns = [(c.id, c.topic, c.msgtype, c.digest, c.msgdef, c.msgcount, c.ext) for c in reader.connections]
        return conns, [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def _mcap_summary(path: Path) -> tuple[Any, ...]:
    from mcap.reader import make_reader

    with mcap_file(path).open("rb") as f:
        s = make_reader(f).get_summary()
    assert s is not None
    schemas = sorted((x.id, x.name, x.encoding, x.data) for x in s.schemas.values())
    channels = sorted((x.id, x.schema_id, x.topic, x.message_encoding, tuple(sorted(x.metadata.items())))
                      for x in s.channels.values())
    st = s.statistics
    return (schemas, channels, (st.message_count, st.schema_count, st.channel_count, st.metadata_count,
                                st.message_start_time, st.message_end_time, dict(st.channel_message_counts)))


@pytest.mark.parametrize("case", [("case04_test3", "physical"), ("irregular", "batch")],
                         ids=["case04_test3", "irregular"])
def test_bag_equals_the_rosbags_writers(case: Any, irregular_bag: Path, tmp_path: Path) -> None:
    ev = evaluation(case, irregular_bag)
    source = "/data/rover.bag"
    counts = write_outputs_bag(ev, tmp_path / "new", source)
    _reference_bag(ev, tmp_path / "ref" / "outputs", source)
    new, ref = tmp_path / "new" / "outputs", tmp_path / "ref" / "outputs"
    files = ["metadata.yaml", "outputs.mcap"]
    assert sorted(p.name for p in new.iterdir()) == sorted(p.name for p in ref.iterdir()) == files
    meta_new = yaml.safe_load((new / "metadata.yaml").read_text())
    assert meta_new == yaml.safe_load((ref / "metadata.yaml").read_text())
    info = meta_new["rosbag2_bagfile_information"]
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]} == {
        msgs.OUTPUT_TOPICS[k][0]: n for k, n in counts.items()}
    assert counts["margin"] == counts["acceleration_limits"] == len(ev.cycles)
    conns_new, msgs_new = _anyreader(new)
    conns_ref, msgs_ref = _anyreader(ref)
    assert conns_new == conns_ref
    assert msgs_new == msgs_ref                               # topics, log times, bytes, order
    assert _mcap_summary(new) == _mcap_summary(ref)


def test_bag_reads_with_the_mcap_index(irregular_bag: Path, tmp_path: Path) -> None:
    """The mcap package's indexed reader (summary, chunk indexes, message indexes, CRCs) and its
    record stream: the messages of the bag, in order; a topic and a time range read by index."""
    from mcap.reader import make_reader
    from mcap.records import Chunk, MessageIndex
    from mcap.stream_reader import StreamReader

    ev = evaluation(("irregular", "batch"), irregular_bag)
    write_outputs_bag(ev, tmp_path)
    path = mcap_file(tmp_path / "outputs")
    _, expected = _anyreader(tmp_path / "outputs")
    with path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and len(summary.chunk_indexes) >= 1
        assert all(c.compression == "zstd" and c.message_index_length > 0 for c in summary.chunk_indexes)
        got = [(ch.topic, m.log_time, bytes(m.data)) for _s, ch, m in reader.iter_messages(log_time_order=False)]
        assert got == expected
        assert all(m.publish_time == m.log_time and m.sequence == 0 for _s, _c, m in reader.iter_messages())
        margins = [(ch.topic, m.log_time) for _s, ch, m in reader.iter_messages(topics=["/stability/margin"])]
        assert [t for _, t in margins] == ev.stamps_ns
        lo, hi = ev.stamps_ns[10], ev.stamps_ns[20]
        window = [m.log_time for _s, _c, m in reader.iter_messages(starting_at=lo, ending_at=hi)]
        assert window == [t for _, t, _ in expected if lo <= t <= hi]
    with path.open("rb") as f:
        records = list(StreamReader(f, validate_crcs=True, emit_chunks=True).records)
    indexes = [r for r in records if isinstance(r, MessageIndex)]
    assert sum(len(r.records) for r in indexes) == len(expected)
    assert sum(isinstance(r, Chunk) for r in records) == len(summary.chunk_indexes)


def test_table_from_the_bag_equals_the_csv(irregular_bag: Path, tmp_path: Path) -> None:
    from rover_stability.results.table import read_csv, table_from_output_bag

    ev = evaluation(("irregular", "batch"), irregular_bag)
    write_outputs(ev, tmp_path / "out")
    got = table_from_output_bag(tmp_path / "out" / "outputs")
    csv = read_csv(tmp_path / "out" / "outputs.csv")
    assert got.columns == csv.columns and len(got) == len(csv)
    for name in csv.columns:
        a, b = got.column(name), csv.column(name)
        if name == "t":
            np.testing.assert_allclose(a - a[0], b - b[0], rtol=0, atol=1e-9)
        elif np.asarray(b).dtype.kind in "fc":
            np.testing.assert_array_equal(a, b, err_msg=name)
        else:
            assert list(a) == list(b), name


def test_all_unknown_cycles_give_empty_numeric_topics(tmp_path: Path) -> None:
    """A recording whose every cycle is UNKNOWN: margin and limits only; the other topics are
    in the bag with no messages, as rosbags' Writer leaves them."""
    from rover_stability.bag.bulk_writer import BulkTopic, write_bulk_bag
    from rover_stability.pipeline.cycle_result import CycleResult

    store = typestore()
    stamps = [1_700_000_000_000_000_000 + k * 20_000_000 for k in range(5)]
    from rover_stability.pipeline.reasons import Reason, ReasonCode

    cycles = [CycleResult(stamp_ns=ns, level=3, reasons=(Reason(ReasonCode.NO_IMU if k else
                                                                ReasonCode.JOINT_ACCELERATION_PENDING),),
                          output=None, model_input=None, compute_time=0.0) for k, ns in enumerate(stamps)]
    settings = msgs.OutputSettings("physical")
    cols = columns_from_cycles(cycles, stamps, settings)
    topics = [BulkTopic(topic, msgtype, msgs.offered_qos(key), cc.encode(store, msgtype, c.fields, len(c)),
                        c.stamp_ns, c.cycle)
              for key, (topic, msgtype) in msgs.OUTPUT_TOPICS.items() for c in [cols[key]]]
    counts = write_bulk_bag(tmp_path / "new" / "outputs", topics, store, {})
    assert counts["/stability/margin"] == counts["/stability/acceleration_limits"] == 5
    assert counts["/stability/normal_forces"] == 0
    with bag_io.open_writer(tmp_path / "ref" / "outputs") as writer:
        conns = {key: writer.add_connection(topic, msgtype, typestore=store, offered_qos_profiles=msgs.offered_qos(key))
                 for key, (topic, msgtype) in msgs.OUTPUT_TOPICS.items()}
        for i, (cycle, ns) in enumerate(zip(cycles, stamps)):
            for key, fields in msgs.cycle_fields(cycle, ns, "physical", sequence=i):
                msgtype = msgs.OUTPUT_TOPICS[key][1]
                writer.write(conns[key], ns, store.serialize_cdr(msgs.to_rosbags(store, msgtype, fields), msgtype))
    new, ref = tmp_path / "new" / "outputs", tmp_path / "ref" / "outputs"
    assert yaml.safe_load((new / "metadata.yaml").read_text()) == yaml.safe_load((ref / "metadata.yaml").read_text())
    assert _anyreader(new) == _anyreader(ref)
    assert _mcap_summary(new) == _mcap_summary(ref)


def test_metadata_text_is_what_rosbags_dumps() -> None:
    """yaml_text (metadata.yaml, the channels' QoS) against ruamel, rosbags' dumper: the QoS
    text byte for byte (it is the channel metadata), any metadata equal as data."""
    from io import StringIO

    from rosbags.rosbag2.metadata import dump_qos_v9
    from ruamel.yaml import YAML

    def ruamel(data: Any) -> str:
        out = StringIO()
        y = YAML(typ="safe")
        y.default_flow_style = False
        y.dump(data, out)
        return out.getvalue()

    for key in ("margin", "normal_forces"):
        profiles = msgs.offered_qos(key, 7)
        assert yaml_text(qos_dicts(profiles)).strip() == ruamel(dump_qos_v9(profiles)).strip()
    tricky = {"custom_data": {"a b": "x: y", "n": "null", "t": "true", "num": "1e3", "path": "/tmp/x.bag",
                              "empty": "", "quote": 'say "hi"\n', "unicode": "m\u00b2"},
              "list": [[], {}, [1, [2]], {"k": [None, False]}], "none": None}
    text = yaml_text(tricky)
    assert yaml.safe_load(text) == tricky
    assert YAML(typ="safe").load(StringIO(text)) == tricky == YAML(typ="safe").load(StringIO(ruamel(tricky)))


# --- the serialiser on its own -------------------------------------------------------------------
TRICKY_MSG = """
uint8[] bytes_first
float64 after_bytes
string[] names
int16 small
float64[] values
bool[3] flags
string[2] pair
geometry_msgs/Vector3[2] points
int64 big
uint8 last_byte
"""


def _random_value(rng: np.random.Generator, leaf: cc.Leaf) -> Any:
    def text() -> str:
        return "".join(rng.choice(list("abcxyz_/\u00e9")) for _ in range(int(rng.integers(0, 8))))

    def numbers(k: int) -> np.ndarray:
        dt = np.dtype(leaf.dtype)
        if leaf.boolean:
            return rng.integers(0, 2, k).astype(bool)
        if dt.kind == "f":
            return rng.normal(size=k).astype(dt)
        info = np.iinfo(dt)
        return rng.integers(max(info.min, -1000), min(info.max, 1000), k, endpoint=True).astype(dt)

    if leaf.kind == cc.SCALAR:
        return numbers(1)[0]
    if leaf.kind == cc.ARRAY:
        return numbers(leaf.count)
    if leaf.kind == cc.SEQUENCE:
        return numbers(int(rng.integers(0, 4)))
    if leaf.kind == cc.STRING:
        return text()
    if leaf.kind == cc.STRING_ARRAY:
        return [text() for _ in range(leaf.count)]
    return [text() for _ in range(int(rng.integers(0, 4)))]


def _rosbags_message(store: Any, msgtype: str, values: dict[str, Any], prefix: str = "") -> Any:
    import dataclasses

    cls = store.types[msgtype]
    kwargs = {}
    defs = dict(store.fielddefs[msgtype][1])
    for f in dataclasses.fields(cls):
        if str(f.type).startswith("ClassVar"):
            continue
        kind, detail = defs[f.name]
        path = prefix + f.name
        if int(kind) == 2:
            kwargs[f.name] = _rosbags_message(store, detail, values, path + ".")
        elif int(kind) == 3 and int(detail[0][0]) == 2:
            kwargs[f.name] = [_rosbags_message(store, detail[0][1], values, f"{path}[{i}].") for i in range(detail[1])]
        else:
            v = values[path]
            kwargs[f.name] = v.item() if isinstance(v, np.generic) and not isinstance(v, np.bool_) else (
                bool(v) if isinstance(v, np.bool_) else v)
    return cls(**kwargs)


@pytest.mark.parametrize("msgtype", ["test_msgs/msg/Tricky", "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/NavSatFix",
                                     "sensor_msgs/msg/JointState", "rover_stability_msgs/msg/StabilityMargin"])
def test_random_messages_serialise_as_rosbags(msgtype: str) -> None:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from rover_stability.bag.typestore import msg_types

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(msg_types())
    store.register(get_types_from_msg(TRICKY_MSG, "test_msgs/msg/Tricky"))
    rng = np.random.default_rng(abs(hash(msgtype)) % 2**32)
    leaves = cc.layout(store, msgtype)
    m = 60
    rows = [{leaf.path: _random_value(rng, leaf) for leaf in leaves} for _ in range(m)]
    cols: dict[str, Any] = {}
    for leaf in leaves:
        vals = [r[leaf.path] for r in rows]
        if leaf.kind == cc.STRING:
            cols[leaf.path] = Strings.of(vals)
        elif leaf.kind in (cc.STRING_ARRAY, cc.STRING_SEQUENCE):
            cols[leaf.path] = Ragged.of_rows(vals, strings=True) if rng.integers(2) else vals
        elif leaf.kind == cc.SEQUENCE:
            cols[leaf.path] = Ragged(np.concatenate(vals), np.array([len(v) for v in vals]))
        else:
            cols[leaf.path] = np.array(vals)
    ours = cc.serialize(store, msgtype, cols, m)
    for i, row in enumerate(rows):
        expected = bytes(store.serialize_cdr(_rosbags_message(store, msgtype, row), msgtype))
        assert ours[i] == expected, (i, ours[i].hex(), expected.hex())


@pytest.mark.parametrize("msgtype", ["test_msgs/msg/Tricky", "sensor_msgs/msg/JointState",
                                     "rover_stability_msgs/msg/StabilityMargin",
                                     "rover_stability_msgs/msg/AccelerationLimits"])
def test_stream_encoder_packs_random_messages_as_rosbags(msgtype: str) -> None:
    """StreamEncoder's one pack per layout: random messages (strings with a two-byte character,
    empty and non-empty sequences, fixed arrays of messages), each encoded on its own layout, then
    again with every number redrawn (the same layout: the pack path), then with a string of the
    same character count but one more UTF-8 byte (a new layout, never the old one's bytes) equal
    rosbags' serialisation of the same values."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from rover_stability.bag.typestore import msg_types

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(msg_types())
    store.register(get_types_from_msg(TRICKY_MSG, "test_msgs/msg/Tricky"))
    rng = np.random.default_rng(abs(hash(msgtype)) % 2**32)
    enc = cc.StreamEncoder(store, msgtype)
    leaves = enc.leaves

    def encoded(row: dict[str, Any]) -> bytes:
        values = [tuple(row[leaf.path]) if leaf.kind in (cc.STRING_ARRAY, cc.STRING_SEQUENCE) else row[leaf.path]
                  for leaf in leaves]
        return enc.payload(values)

    def rosbags_bytes(row: dict[str, Any]) -> bytes:
        return bytes(store.serialize_cdr(_rosbags_message(store, msgtype, row), msgtype))

    strings = [leaf.path for leaf in leaves if leaf.kind == cc.STRING]
    for _ in range(25):
        row = {leaf.path: _random_value(rng, leaf) for leaf in leaves}
        again = {leaf.path: (row[leaf.path] if leaf.kind in (cc.STRING, cc.STRING_ARRAY, cc.STRING_SEQUENCE) else
                             _random_value(rng, leaf) if leaf.kind != cc.SEQUENCE else
                             _random_value(rng, cc.Leaf(leaf.path, cc.ARRAY, leaf.dtype, len(row[leaf.path]),
                                                        leaf.boolean)))
                 for leaf in leaves}
        wider = dict(again)
        if strings and again[strings[0]]:      # the same characters but the first, a two-byte one
            wider[strings[0]] = "\u00e9" + again[strings[0]][1:]
        for r in (row, again, wider):
            assert encoded(r) == rosbags_bytes(r)


def test_columns_are_checked_against_the_message_definition() -> None:
    store = typestore()
    msgtype = "rover_stability_msgs/msg/NormalForces"
    good = {"header.stamp.sec": np.array([1]), "header.stamp.nanosec": np.array([2]),
            "header.frame_id": Strings.of(["f"]), "normal_force": np.zeros((1, 4)),
            "in_contact": np.ones((1, 4), bool), "contact_case": np.array([1]),
            "contact_case_name": Strings.of(["four_symmetric"])}
    assert len(cc.serialize(store, msgtype, good, 1)[0]) > 0
    with pytest.raises(ValueError, match="no column for field 'contact_case'"):
        cc.encode(store, msgtype, {k: v for k, v in good.items() if k != "contact_case"}, 1)
    with pytest.raises(ValueError, match="no such field"):
        cc.encode(store, msgtype, {**good, "extra": np.zeros(1)}, 1)
    with pytest.raises(ValueError, match="normal_force: shape"):
        cc.encode(store, msgtype, {**good, "normal_force": np.zeros((1, 3))}, 1)
    with pytest.raises(ValueError, match="contact_case: value outside uint8"):
        cc.encode(store, msgtype, {**good, "contact_case": np.array([256])}, 1)
    with pytest.raises(ValueError, match="contact_case: not an integer"):
        cc.encode(store, msgtype, {**good, "contact_case": np.array([math.nan])}, 1)
    with pytest.raises(ValueError, match="sequences of messages"):
        cc.layout(store, "diagnostic_msgs/msg/DiagnosticArray")
