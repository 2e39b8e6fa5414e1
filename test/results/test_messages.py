"""rover_stability_msgs end to end: every .msg of msg_defs/rover_stability_msgs/msg

* published by one process and received by another over real DDS (rclpy, localhost only);
* written to a rosbag2 MCAP bag with rosbags and read back by rosbags and by mcap-ros2;
* hashed by rosbags to the same RIHS01 type hash that rosidl generated (and that the publisher
  announces on the ROS graph).

Values are non-trivial (both signs, NaN, +/-Inf, non-ASCII strings) and compared decoded.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msg_values
import pytest
import yaml
from conftest import REPO_ROOT, TEST_DIR, unique_name

from rover_stability.bag.typestore import MSG_PACKAGE, msg_dir, msg_type_names, typestore

SOURCE_MSG_DIR = REPO_ROOT / "msg_defs" / MSG_PACKAGE / "msg"
INSTALLED_SHARE = Path(sys.prefix) / "share" / MSG_PACKAGE
TYPE_NAMES: list[str] = [f"{MSG_PACKAGE}/msg/{p.stem}" for p in sorted(SOURCE_MSG_DIR.glob("*.msg"))]


def short(typename: str) -> str:
    return typename.rsplit("/", 1)[-1]


def topic_of(typename: str, namespace: str = "/rsm_test") -> str:
    return f"{namespace}/{short(typename)}"


def rosidl_hashes(typename: str) -> dict[str, str]:
    """The type hashes rosidl generated for a type (itself and the types it references)."""
    path = INSTALLED_SHARE / "msg" / f"{short(typename)}.json"
    data = json.loads(path.read_text(encoding="utf-8"))
    return {item["type_name"]: item["hash_string"] for item in data["type_hashes"]}


@pytest.fixture(scope="module")
def store() -> Any:
    return typestore()


# --- the installed package ----------------------------------------------------------------------
def test_message_set_is_complete() -> None:
    assert len(TYPE_NAMES) >= 6, TYPE_NAMES
    assert msg_dir() == INSTALLED_SHARE / "msg", "the msg build did not install the .msg files"
    assert msg_type_names() == TYPE_NAMES
    assert msg_type_names(SOURCE_MSG_DIR) == TYPE_NAMES


@pytest.mark.parametrize("typename", TYPE_NAMES, ids=short)
def test_installed_definition_is_current(typename: str) -> None:
    """The venv holds the build of the current msg_defs (make setup rebuilds on change)."""
    name = short(typename)
    source = (SOURCE_MSG_DIR / f"{name}.msg").read_text(encoding="utf-8")
    installed = (INSTALLED_SHARE / "msg" / f"{name}.msg").read_text(encoding="utf-8")
    assert installed == source
    cls = msg_values.rclpy_class(typename)
    assert cls.__module__.startswith(f"{MSG_PACKAGE}.msg.")


@pytest.mark.parametrize("typename", TYPE_NAMES, ids=short)
def test_rihs01_hash_matches_rosidl(store: Any, typename: str) -> None:
    hashes = rosidl_hashes(typename)
    assert hashes[typename].startswith("RIHS01_")
    for name, expected in hashes.items():  # the type and every type it references
        assert store.hash_rihs01(name) == expected, name


@pytest.mark.parametrize("typename", TYPE_NAMES, ids=short)
def test_constants_match_rclpy(store: Any, typename: str) -> None:
    cls = msg_values.rclpy_class(typename)
    for name, value in msg_values.constants(store, typename).items():
        assert getattr(cls, name) == value, name


# --- two processes over DDS -------------------------------------------------------------------
@pytest.mark.ros
def test_publish_and_receive_across_processes(
    store: Any,
    tmp_path: Path,
    rclpy_context: Any,
    spawn_python: Callable[..., subprocess.Popen[str]],
) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    # Unique topics and node name: another test session may share the domain.
    namespace = "/" + unique_name("rsm_test")
    publisher_node = unique_name("rsm_test_publisher")
    spec = {
        topic_of(name, namespace): {
            "type": name, "tree": msg_values.sample_tree(store, name, seed=i + 1)
        }
        for i, name in enumerate(TYPE_NAMES)
    }
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps(spec), encoding="utf-8")
    child = spawn_python(TEST_DIR / "_publish_messages.py", str(spec_path), "60", publisher_node)

    node = rclpy.create_node(unique_name("rsm_test_subscriber"), context=rclpy_context)
    qos = QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    received: dict[str, Any] = {}
    for topic, item in spec.items():
        node.create_subscription(
            msg_values.rclpy_class(item["type"]),
            topic,
            lambda msg, topic=topic: received.setdefault(topic, msg),
            qos,
        )
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)

    def remote_publishers(topic: str) -> list[Any]:
        return [
            info
            for info in node.get_publishers_info_by_topic(topic)
            if info.node_name == publisher_node
        ]

    def graph_complete() -> bool:
        # Node names reach the graph later than DDS endpoints (via ros_discovery_info).
        return all(len(remote_publishers(topic)) == 1 for topic in spec)

    try:
        deadline = time.monotonic() + 45.0
        while time.monotonic() < deadline and not (
            len(received) == len(spec) and graph_complete()
        ):
            if child.poll() is not None:
                pytest.fail(f"publisher exited {child.returncode}: {child.stderr.read()}")
            executor.spin_once(timeout_sec=0.1)
        assert set(received) == set(spec), f"received only {sorted(received)}"

        for topic, item in spec.items():
            got = msg_values.to_tree(store, item["type"], received[topic])
            msg_values.assert_equal_trees(item["tree"], got, f"rclpy {topic}")

        # The ROS graph: the remote publisher, its type and its RIHS01 hash (from the C
        # typesupport) match the rosidl JSON and rosbags.
        topics = dict(node.get_topic_names_and_types())
        for topic, item in spec.items():
            assert topics.get(topic) == [item["type"]]
            infos = remote_publishers(topic)
            assert len(infos) == 1, (topic, node.get_publishers_info_by_topic(topic))
            graph_hash = str(infos[0].topic_type_hash)
            assert graph_hash == rosidl_hashes(item["type"])[item["type"]]
            assert graph_hash == store.hash_rihs01(item["type"])
    finally:
        executor.shutdown()
        node.destroy_node()


# --- rosbag2 MCAP -----------------------------------------------------------------------------
def test_bag_roundtrip_rosbags_and_mcap(store: Any, tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    infinite = QosTime(0, 0)  # rosbag2's "default"/unset duration
    qos = Qos(
        history=QosHistory.KEEP_LAST,
        depth=10,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.TRANSIENT_LOCAL,
        deadline=infinite,
        lifespan=infinite,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=infinite,
        avoid_ros_namespace_conventions=False,
    )
    bag = tmp_path / "bag"
    expected: dict[str, list[dict[str, Any]]] = {}
    stamps: dict[str, list[int]] = {}
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for i, name in enumerate(TYPE_NAMES):
            topic = topic_of(name)
            connection = writer.add_connection(
                topic, name, typestore=store, offered_qos_profiles=[qos]
            )
            for j in range(3):
                tree = msg_values.sample_tree(store, name, seed=100 + 10 * i + j)
                stamp = 1_700_000_000_000_000_000 + j * 100_000_000 + i * 1_000
                raw = store.serialize_cdr(msg_values.to_rosbags(store, name, tree), name)
                writer.write(connection, stamp, raw)
                expected.setdefault(topic, []).append(tree)
                stamps.setdefault(topic, []).append(stamp)

    # metadata.yaml as rosbag2 (Jazzy) reads it
    meta = yaml.safe_load((bag / "metadata.yaml").read_text(encoding="utf-8"))
    info = meta["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["message_count"] == 3 * len(TYPE_NAMES)
    by_topic = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    for name in TYPE_NAMES:
        entry = by_topic[topic_of(name)]
        assert entry["message_count"] == 3
        assert entry["topic_metadata"]["type"] == name
        assert entry["topic_metadata"]["type_description_hash"] == rosidl_hashes(name)[name]
        assert entry["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"

    # rosbags
    got: dict[str, list[dict[str, Any]]] = {}
    with Reader(bag) as reader:
        for connection in reader.connections:
            assert connection.digest == store.hash_rihs01(connection.msgtype)
            assert list(connection.ext.offered_qos_profiles) == [qos]
        for connection, stamp, raw in reader.messages():
            msg = store.deserialize_cdr(raw, connection.msgtype)
            got.setdefault(connection.topic, []).append(
                msg_values.to_tree(store, connection.msgtype, msg)
            )
            assert stamp in stamps[connection.topic]
    assert set(got) == set(expected)
    for topic, trees in expected.items():
        for index, tree in enumerate(trees):
            msg_values.assert_equal_trees(tree, got[topic][index], f"rosbags {topic}[{index}]")

    # mcap + mcap-ros2-support, an independent reader
    (mcap_file,) = bag.glob("*.mcap")
    decoded_trees: dict[str, list[dict[str, Any]]] = {}
    with mcap_file.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        for channel in summary.channels.values():
            profiles = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            assert profiles[0]["reliability"] in (1, "reliable")
            assert profiles[0]["durability"] in (1, "transient_local")
            assert profiles[0]["depth"] == 10
            assert channel.message_encoding == "cdr"
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            assert schema is not None and schema.encoding == "ros2msg"
            assert schema.name == TYPE_NAMES[[topic_of(n) for n in TYPE_NAMES].index(channel.topic)]
            assert message.log_time in stamps[channel.topic]
            decoded_trees.setdefault(channel.topic, []).append(
                msg_values.to_tree(store, schema.name, decoded)
            )
    for topic, trees in expected.items():
        assert len(decoded_trees[topic]) == len(trees)
        for index, tree in enumerate(trees):
            msg_values.assert_equal_trees(tree, decoded_trees[topic][index], f"mcap {topic}[{index}]")


def test_sample_values_are_non_trivial(store: Any) -> None:
    """Guard for the helper: the values exercise signs, NaN, infinities and UTF-8."""
    floats: list[float] = []
    strings: list[str] = []

    def walk(value: Any) -> None:
        if isinstance(value, dict):
            for item in value.values():
                walk(item)
        elif isinstance(value, list):
            for item in value:
                walk(item)
        elif isinstance(value, float):
            floats.append(value)
        elif isinstance(value, str):
            strings.append(value)

    for i, name in enumerate(TYPE_NAMES):
        walk(msg_values.sample_tree(store, name, seed=i + 1))
    assert any(math.isnan(x) for x in floats)
    assert any(math.isinf(x) for x in floats)
    assert any(x < 0 for x in floats if math.isfinite(x))
    assert len({x for x in floats if math.isfinite(x)}) > 20
    assert any(not s.isascii() for s in strings)
