"""Helpers of the bag tests (test_bags.py, test_evaluate.py, test_replay.py): read bags back with
rosbags and with mcap + mcap-ros2-support as plain trees (msg_values.to_tree), compare trees
with a tolerance, run the CLI in a child process, and write broken bags.

Nothing here uses the package's own bag readers, so the tests check them independently.
"""

from __future__ import annotations

import math
import shutil
import struct
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import msg_values
import numpy as np
import yaml
from conftest import package_env

from rover_stability.bag.typestore import typestore

#: Run the CLI in a child: :func:`cli_command` (the venv's python, so the ROS wheels' bootstrap
#: applies; PYTHONPATH is inherited).
CLI = "import sys; from rover_stability.cli.main import main; sys.exit(main())"


def cli_command(*args: Any) -> list[str]:
    """``[sys.executable, -P, -c, CLI, *args]``: -P keeps the working directory (the repository root
    under ``make test``) off sys.path, so the child imports the copy of rover_stability its
    environment names (conftest.package_env), not the source tree in the cwd, whose numba kernels a
    fresh clone has not compiled (about a minute of CPU in the first child that needs them)."""
    return [sys.executable, "-P", "-c", CLI, *map(str, args)]


Trees = dict[str, list[tuple[int, dict[str, Any]]]]


def run_cli(args: list[str], env: Mapping[str, str], timeout: float = 300.0,
            cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """``rover-stability ARGS`` in a child process (text output captured, no check)."""
    return subprocess.run(cli_command(*args), env=package_env(env), cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, check=False)


def cli_in_process(args: list[Any]) -> subprocess.CompletedProcess[str]:
    """``rover-stability ARGS`` in this process (the CLI's own main, stdout and stderr captured):
    for error paths, which need no process of their own."""
    import contextlib
    import io

    from rover_stability.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:          # argparse errors
            code = exc.code if isinstance(exc.code, int) else 1
    return subprocess.CompletedProcess(["rover-stability", *map(str, args)], code, out.getvalue(), err.getvalue())


def stamp_ns(tree: dict[str, Any]) -> int:
    stamp = tree["header"]["stamp"]
    return stamp["sec"] * 1_000_000_000 + stamp["nanosec"]


def rosbags_trees(bag: Path) -> Trees:
    """topic -> [(log time ns, tree)] in file order, read with rosbags' rosbag2 Reader."""
    from rosbags.rosbag2 import Reader

    store = typestore()
    out: Trees = {}
    with Reader(bag) as reader:
        for conn, logtime, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            out.setdefault(conn.topic, []).append((logtime, msg_values.to_tree(store, conn.msgtype, msg)))
    return out


def mcap_file(bag: Path) -> Path:
    (path,) = sorted(Path(bag).glob("*.mcap"))
    return path


def mcap_trees(bag: Path) -> tuple[Trees, dict[str, Any]]:
    """(topic -> [(log time ns, tree)], topic -> channel) read with mcap + mcap-ros2-support."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    store = typestore()
    out: Trees = {}
    channels: dict[str, Any] = {}
    with mcap_file(bag).open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            channels[channel.topic] = channel
            out.setdefault(channel.topic, []).append(
                (message.log_time, msg_values.to_tree(store, schema.name, decoded)))
    return out, channels


def messages_in_stream(path: Path) -> int:
    """Messages readable from an MCAP file that has no summary or footer yet (a streaming
    reader over the complete chunks)."""
    from mcap.exceptions import McapError
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    count = 0
    with path.open("rb") as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    count += 1
        except (McapError, EOFError, ValueError, struct.error):  # the file ends inside a record
            pass
    return count


def metadata(bag: Path) -> dict[str, Any]:
    return yaml.safe_load((Path(bag) / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]


def max_difference(expected: Any, actual: Any, path: str = "") -> tuple[float, str]:
    """(largest |difference| of the float leaves, where); (inf, where) when anything else
    (structure, ints, strings, bools, the NaN pattern) differs."""
    if isinstance(expected, dict):
        if not isinstance(actual, dict) or expected.keys() != actual.keys():
            return math.inf, path
        best = (0.0, "")
        for key in expected:
            d = max_difference(expected[key], actual[key], f"{path}.{key}")
            if d[0] > best[0]:
                best = d
        return best
    if isinstance(expected, list):
        if not isinstance(actual, list) or len(expected) != len(actual):
            return math.inf, path
        best = (0.0, "")
        for i, (e, a) in enumerate(zip(expected, actual)):
            d = max_difference(e, a, f"{path}[{i}]")
            if d[0] > best[0]:
                best = d
        return best
    if isinstance(expected, float):
        if not isinstance(actual, float) or math.isnan(expected) != math.isnan(actual):
            return math.inf, path
        if math.isnan(expected) or expected == actual:
            return 0.0, path
        return abs(expected - actual), path
    return (0.0, path) if type(expected) is type(actual) and expected == actual else (math.inf, path)


def assert_bags_close(expected: Trees, actual: Trees, tol: float = 1e-9, topics: list[str] | None = None) -> None:
    """Same topics, the same messages per topic in header-stamp order, floats within tol."""
    names = sorted(expected) if topics is None else topics
    assert sorted(actual) == sorted(expected) if topics is None else all(t in actual for t in names)
    for topic in names:
        exp = sorted(expected[topic], key=lambda item: stamp_ns(item[1]))
        act = sorted(actual[topic], key=lambda item: stamp_ns(item[1]))
        assert len(exp) == len(act), f"{topic}: {len(exp)} messages expected, got {len(act)}"
        for i, ((_, e), (_, a)) in enumerate(zip(exp, act)):
            d, where = max_difference(e, a, topic)
            assert d <= tol, f"{topic}[{i}] (stamp {stamp_ns(e)}): {where} differs by {d}: {e} vs {a}"


#: StabilityMargin's and AccelerationLimits' publication fields (results/messages.PUBLICATION_FIELDS).
PUBLICATION = ("sequence", "session_id", "auth_code")


def node_publication(recorded: Trees) -> Trees:
    """A node's recording with the publication fields checked and left out, to compare with
    evaluate's outputs: per state topic, sequences consecutive in stamp order (the node counts
    from 0 per activation; the replay's handshake probes come first), one non-zero session id for
    both topics, zero auth codes (no key)."""
    sessions = set()
    out: Trees = {}
    for topic, items in recorded.items():
        if items and "sequence" in items[0][1]:        # the state topics (others may have no header)
            items = sorted(items, key=lambda item: stamp_ns(item[1]))
            seqs = [tree["sequence"] for _, tree in items]
            assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), f"{topic}: sequences {seqs[:5]}..."
            sessions |= {tree["session_id"] for _, tree in items}
            assert all(not any(tree["auth_code"]) for _, tree in items), topic
            items = [(t, {k: v for k, v in tree.items() if k not in PUBLICATION}) for t, tree in items]
        out[topic] = items
    assert len(sessions) == 1 and 0 not in sessions, sessions
    return out


def offline_publication(offline: Trees) -> Trees:
    """Evaluate's outputs with the publication fields checked (sequence = the message's index from
    0, session 0, zero code) and left out."""
    out: Trees = {}
    for topic, items in offline.items():
        if items and "sequence" in items[0][1]:
            items = sorted(items, key=lambda item: stamp_ns(item[1]))
            assert [(tree["sequence"], tree["session_id"], any(tree["auth_code"])) for _, tree in items] == \
                [(i, 0, False) for i in range(len(items))], topic
            items = [(t, {k: v for k, v in tree.items() if k not in PUBLICATION}) for t, tree in items]
        out[topic] = items
    return out


def copy_bag(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def truncate(bag: Path, fraction: float = 0.5) -> Path:
    path = mcap_file(bag)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])
    return path


def corrupt(bag: Path, start_fraction: float = 0.3, length: int = 4000) -> Path:
    path = mcap_file(bag)
    data = bytearray(path.read_bytes())
    start = int(len(data) * start_fraction)
    for i in range(start, min(start + length, len(data))):
        data[i] ^= 0x5A
    path.write_bytes(bytes(data))
    return path


def write_bag_without(src: Path, dst: Path, drop_topic: str | None = None,
                      rename_type: tuple[str, str] | None = None) -> Path:
    """A copy of an input bag without one topic, or with one topic's messages declared under
    another (unknown) type name, written with rosbags directly (independent of the package)."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    store = typestore()
    with Reader(src) as reader, Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for c in reader.connections:
            if c.topic == drop_topic:
                continue
            if rename_type is not None and c.topic == rename_type[0]:
                conns[c.id] = writer.add_connection(c.topic, rename_type[1], msgdef=c.msgdef.data,
                                                    rihs01="RIHS01_" + "0" * 64)
            else:
                conns[c.id] = writer.add_connection(c.topic, c.msgtype, typestore=store)
        for c, t, raw in reader.messages():
            if c.id in conns:
                writer.write(conns[c.id], t, raw)
    return dst


def write_irregular_output_bag_inputs(path: Path) -> None:
    """The input bag of test_outputs_bag's irregular evaluation (and of the live replay of it):
    Example 1 from 110 s at 50 Hz for 3 s with: a 0.4 s gap in every topic (the joint
    estimator restarts: UNKNOWN), 0.35 s without IMU (stale), and wheels hinted NO_CONTACT:
    LR (a triangle: a diagonal edge), then LR + RR (two wheels: a line), then three wheels (no
    support)."""
    from rover_stability.bag import bag_io
    from rover_stability.bag.thesis_bags import slice_series
    from rover_stability.model.rover_parameters import load_params
    from rover_stability.scenarios.thesis_scenarios import generate, get_scenario

    series = slice_series(generate(get_scenario(4, 3), load_params(), 50.0), 110.0, 113.0)
    out = []
    for kind, ns, msg in bag_io.scenario_messages(series):
        t = (ns - bag_io.SCENARIO_EPOCH_NS) / 1e9 - 110.0
        if 1.0 < t < 1.4 or (kind == "imu" and 2.0 < t < 2.35):
            continue
        if kind == "terrain":
            hint = np.array(msg.contact_hint, dtype=np.uint8)
            if 0.3 < t < 0.7:
                hint[3] = 2                                   # LR off: rf, rr, lf
            elif 0.7 <= t < 0.9:
                hint[[1, 3]] = 2                              # the rear off: a line rf-lf
            elif 2.4 < t < 2.6:
                hint[[0, 1, 3]] = 2                           # one wheel: no support
            msg.contact_hint = hint
        out.append((kind, ns, msg))
    qos = [bag_io.input_qos()]
    bag_io.write_bag(path, [(kind, *bag_io.INPUT_TOPICS[kind], qos) for kind in bag_io.STEP_ORDER], out)


MS = 1_000_000


def _restamped(msg: Any, ns: int) -> Any:
    """A copy of a rosbags message with the header stamp `ns`."""
    import copy

    from rover_stability.pipeline.stamps import split_ns

    out = copy.deepcopy(msg)
    out.header.stamp.sec, out.header.stamp.nanosec = split_ns(ns)
    return out


def write_late_bag(path: Path) -> list[tuple[int, str, int, Any]]:
    """Example 1 from 108 s, 1.6 s at 50 Hz, with messages logged after later ones (log time !=
    stamp): the IMU of step 10 after step 13's joint state; the IMU of step 30 and a copy stamped
    10 ms later right after step 31's IMU (both behind the last accepted stamp, the second after
    the first: the guard compares with the last accepted stamp, not the previous message); the
    terrain of step 50 right after step 51's; the joint state of step 60 after step 61's.
    Returns (log time, kind, stamp, message) in the order written."""
    from rover_stability.bag import bag_io
    from rover_stability.bag.thesis_bags import slice_series
    from rover_stability.model.rover_parameters import load_params
    from rover_stability.scenarios.thesis_scenarios import generate, get_scenario

    series = slice_series(generate(get_scenario(4, 3), load_params(), 50.0), 108.0, 109.6)
    steps: list[list[tuple[str, int, Any]]] = []
    for kind, ns, msg in bag_io.scenario_messages(series):
        if kind == "imu":
            steps.append([])
        steps[-1].append((kind, ns, msg))
    held = {(10, "imu"): (13, "joint_states"), (30, "imu"): (31, "imu"), (50, "terrain"): (51, "terrain"),
            (60, "joint_states"): (61, "joint_states")}
    after: dict[tuple[int, str], list[tuple[str, int, Any]]] = {}
    for (k, kind), where in held.items():
        ns, msg = next((s, m) for kd, s, m in steps[k] if kd == kind)
        after.setdefault(where, []).append((kind, ns, msg))
        if (k, kind) == (30, "imu"):
            after[where].append((kind, ns + 10 * MS, _restamped(msg, ns + 10 * MS)))
    written = []
    for k, step in enumerate(steps):
        for kind, ns, msg in step:
            if (k, kind) in held:
                continue
            written.append((ns, kind, ns, msg))
            # after a joint state: logged 1 ns later (at its log time it would come before it)
            log = ns + (kind == "joint_states")
            written.extend((log, kd, s, m) for kd, s, m in after.get((k, kind), []))
    qos = [bag_io.input_qos()]
    topics = [(kind, *bag_io.INPUT_TOPICS[kind], qos) for kind in bag_io.STEP_ORDER]
    bag_io.write_bag(path, topics, [(kind, log, msg) for log, kind, _s, msg in written])
    return written
