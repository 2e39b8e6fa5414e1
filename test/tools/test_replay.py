"""``rover-stability replay`` through a live ``stability_monitor`` over real DDS (localhost, the
test's own ROS_DOMAIN_ID), the incremental recording, interruption, errors, and the demo.

The recorded outputs of the live node (sync_policy stamp) must equal evaluate's offline outputs
for the same bag, byte for byte. Bags are short slices of Example 1 to keep the runtime moderate.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from bag_helpers import (
    assert_bags_close,
    cli_command,
    cli_in_process,
    mcap_trees,
    messages_in_stream,
    metadata,
    node_publication,
    offline_publication,
    rosbags_trees,
    run_cli,
    stamp_ns,
    write_bag_without,
    write_irregular_output_bag_inputs,
    write_late_bag,
)

from rover_stability.bag.thesis_bags import generate_bags
from rover_stability.results.authentication import TAIL_BYTES as PUBLICATION_TAIL_BYTES
from rover_stability.results.messages import NODE_OWN_TOPICS, OUTPUT_TOPICS, STATE_KEYS
from rover_stability.tools import demo
from rover_stability.tools.evaluate import evaluate_bag

#: The state topics (margin, acceleration limits): their last bytes are the node's publication fields.
STATE_TOPICS = frozenset(OUTPUT_TOPICS[key][0] for key in STATE_KEYS)

SCENARIO = "case04_test3"
RATE = 20.0
MARKERS, DIAGNOSTICS = NODE_OWN_TOPICS["markers"][0], NODE_OWN_TOPICS["diagnostics"][0]


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Example 1 slices: 'short' 110-120 s (201 cycles), 'tiny' 120-125 s (101), 'long' 60-160 s
    (2001, for the interruption), and evaluate's outputs of 'short' and 'tiny'."""
    root = tmp_path_factory.mktemp("replay_bags")
    out: dict[str, Path] = {}
    for name, (start, end) in {"short": (110.0, 120.0), "tiny": (120.0, 125.0), "long": (60.0, 160.0)}.items():
        generate_bags(root / name, rate_hz=RATE, names=[SCENARIO], start=start, end=end)
        out[name] = root / name / SCENARIO
    for name in ("short", "tiny"):
        evaluate_bag(out[name], root / f"eval_{name}")
        out[f"eval_{name}"] = root / f"eval_{name}" / "outputs"
    return out


def _node_pid(stdout: str) -> int:
    for line in stdout.splitlines():
        if line.startswith("started stability_monitor (pid "):
            return int(line.split("(pid ")[1].split(",")[0])
    raise AssertionError(f"no node pid in the output:\n{stdout}")


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # a zombie is gone for our purpose (its parent, the replay, has exited)
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
    except OSError:
        return True


def _check_recording(rec: Path, status: str) -> dict[str, Any]:
    info = metadata(rec)
    assert info["storage_identifier"] == "mcap" and info["version"] == 9
    assert info["custom_data"]["rover_stability.recording_status"] == status
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]
           for t in info["topics_with_message_count"]}
    # the QoS the node's publishers offer, as discovered (DDS discovery carries no history depth)
    assert (qos["/stability/margin"]["reliability"], qos["/stability/margin"]["durability"]) == \
        ("reliable", "transient_local")
    assert qos["/stability/normal_forces"]["durability"] == "volatile"
    return info


def _payloads(bag: Path) -> dict[str, list[bytes]]:
    """topic -> the bag's serialized messages, in the bag's order (rosbags' reader, raw bytes)."""
    from rover_stability.bag.bag_io import open_reader

    out: dict[str, list[bytes]] = {}
    reader = open_reader(bag)
    try:
        for conn, _t, data in reader.messages():
            out.setdefault(conn.topic, []).append(bytes(data))
    finally:
        reader.close()
    return out


def test_fast_replay_through_the_node_equals_evaluate(bags: dict[str, Path], tmp_path: Path,
                                                      ros_env: dict[str, str]) -> None:
    rec = tmp_path / "rec"
    result = run_cli(["replay", bags["short"], "--fast", "--with-node", "--record", rec], ros_env, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "in:  /imu/data 201, /terrain 201, /joint_states 201" in result.stdout
    assert "201 of 201 cycles with a margin" in result.stdout
    assert "/stability/margin 201" in result.stdout and "/stability/normal_forces 200" in result.stdout
    assert "/stability/criteria 200" in result.stdout
    assert _gone(_node_pid(result.stdout))
    assert f"recording into {rec}" in result.stdout
    _check_recording(rec, "complete")
    recorded = rosbags_trees(rec)
    offline = rosbags_trees(bags["eval_short"])
    # every topic, the peer criteria and UniversalMoment's attitude included
    assert {"/stability/criteria", "/stability/universal_moment"} <= set(recorded)
    assert len(recorded["/stability/criteria"]) == 200
    assert all(set(tree["attitude"]) == {"x", "y", "z"} for _, tree in recorded["/stability/universal_moment"])
    assert set(recorded) == set(offline) | {MARKERS, DIAGNOSTICS}
    assert_bags_close(offline_publication(offline), node_publication(recorded), tol=1e-9, topics=sorted(offline))
    _check_markers_and_diagnostics(rec, recorded)
    # and byte for byte: the node publishes the CDR evaluate's outputs bag holds (between
    # processes Fast DDS appends zeros up to a multiple of 4 bytes: the recording holds the
    # node's bytes and that padding; the state topics' publication fields differ: the node's
    # session and sequence)
    _assert_recording_is_evaluates_bytes(rec, bags["eval_short"])
    assert len(_payloads(rec)["/stability/margin"]) == 201
    # evaluate's CSV (attitude, peer criteria, time to tip) equals the recording read as a table
    from rover_stability.results.table import load_results, read_csv

    table = read_csv(bags["eval_short"].parent / "outputs.csv")
    live = load_results(rec)
    assert live.columns == table.columns and np.array_equal(live.level, table.level)
    for name in ("roll", "pitch", "yaw", "margin_min", "fasm_min", "ssm_min", "nesm_min", "dsm_min", "time_to_tip"):
        np.testing.assert_allclose(live.column(name), table.column(name), atol=1e-9, rtol=0, err_msg=name)
    # log time = header stamp, and the independent reader agrees
    for topic, items in recorded.items():
        for logtime, tree in items if topic in offline else ():
            assert logtime == tree["header"]["stamp"]["sec"] * 10**9 + tree["header"]["stamp"]["nanosec"]
    by_mcap, channels = mcap_trees(rec)
    assert set(channels) == set(recorded)
    assert_bags_close(recorded, by_mcap, tol=0.0, topics=sorted(offline))
    for topic in (MARKERS, DIAGNOSTICS):  # no header of their own (markers), or on another clock
        assert sorted(t for t, _ in by_mcap[topic]) == sorted(t for t, _ in recorded[topic])
    assert dict(by_mcap[MARKERS]) == dict(recorded[MARKERS])


def _check_markers_and_diagnostics(rec: Path, recorded: dict[str, list[tuple[int, Any]]]) -> None:
    """The recording holds visualization_msgs/MarkerArray on /stability/markers (the support
    polygon of known cycles, the last cycle's markers, log time = their stamp) and
    diagnostic_msgs/DiagnosticArray on /diagnostics (log time on the inputs' clock, inside the
    margins' span), and config/foxglove_layout.json shows them: its 3D panel's marker topic and
    followed frame, and the topic of every message path, are the recording's."""
    import json

    from conftest import REPO_ROOT

    types = {t["topic_metadata"]["name"]: t["topic_metadata"]["type"]
             for t in metadata(rec)["topics_with_message_count"]}
    assert types[MARKERS] == "visualization_msgs/msg/MarkerArray"
    assert types[DIAGNOSTICS] == "diagnostic_msgs/msg/DiagnosticArray"
    margins = [t for t, _ in recorded["/stability/margin"]]
    arrays, diagnostics = recorded[MARKERS], recorded[DIAGNOSTICS]
    assert len(arrays) >= 2 and len(diagnostics) >= 1
    for logtime, tree in arrays:
        assert tree["markers"][0]["action"] == 3  # DELETEALL first
        assert {stamp_ns(m) for m in tree["markers"]} == {logtime} and logtime in margins
    assert max(t for t, _ in arrays) == max(margins)  # the last cycle's markers
    assert any(m["ns"] == "support_polygon" for _, tree in arrays for m in tree["markers"])
    frames = {m["header"]["frame_id"] for _, tree in arrays for m in tree["markers"]}
    for logtime, tree in diagnostics:
        assert min(margins) <= logtime <= max(margins) and tree["status"]
    layout = json.loads((REPO_ROOT / "config" / "foxglove_layout.json").read_text())["configById"]
    (three_d,) = [v for k, v in layout.items() if k.startswith("3D!")]
    assert three_d["topics"][MARKERS]["visible"] and frames == {three_d["followTf"]}
    paths = [p["value"] for k, v in layout.items() if k.startswith("Plot!") for p in v["paths"]]
    paths += [v.get("path") or v.get("topicPath") for k, v in layout.items()
              if k.split("!")[0] in ("Indicator", "RawMessages")]
    assert paths and {p.split(".", 1)[0] for p in paths} <= set(types)


def _assert_recording_is_evaluates_bytes(rec: Path, offline: Path) -> None:
    """Every topic of the recording holds evaluate's outputs bag's messages, byte for byte
    (between processes Fast DDS appends zeros up to a multiple of 4 bytes); the recording also holds
    the node's own /stability/markers and /diagnostics."""
    live_bytes, offline_bytes = _payloads(rec), _payloads(offline)
    assert set(live_bytes) == set(offline_bytes) | {MARKERS, DIAGNOSTICS}
    for topic, payloads in offline_bytes.items():
        live = live_bytes[topic]
        assert len(live) == len(payloads), topic
        tail = PUBLICATION_TAIL_BYTES if topic in STATE_TOPICS else 0
        for i, (a, b) in enumerate(zip(live, payloads)):
            body = len(b) - tail
            assert a[:body] == b[:body] and a[len(b):] == bytes(len(a) - len(b)) and len(a) - len(b) < 4, (topic, i)


@pytest.mark.exhaustive          # ~9 s; the default run checks the node's stand-in (test_arrival_order)
def test_replay_of_late_messages_through_the_node_equals_evaluate(tmp_path: Path, ros_env: dict[str, str]) -> None:
    """A bag whose log order is not its stamp order (bag_helpers.write_late_bag: a late IMU,
    terrain and joint state): the replay publishes it in arrival order, as a recorder received
    it, and the live node's recording is evaluate's outputs bag (which takes the messages in the
    same order) byte for byte, the late messages' refusals included."""
    bag = tmp_path / "late"
    write_late_bag(bag)
    evaluate_bag(bag, tmp_path / "eval")
    rec = tmp_path / "rec"
    result = run_cli(["replay", bag, "--fast", "--with-node", "--record", rec], ros_env, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    _assert_recording_is_evaluates_bytes(rec, tmp_path / "eval" / "outputs")
    reasons = [tree["reason"] for _t, tree in rosbags_trees(rec)["/stability/margin"]]
    assert sum(r.startswith("imu stamp went backwards") for r in reasons) == 1
    assert sum(r.startswith("joint_states stamp went backwards") for r in reasons) == 1


@pytest.mark.exhaustive
def test_irregular_replay_with_the_envelope_equals_evaluate_byte_for_byte(tmp_path: Path,
                                                                           ros_env: dict[str, str]) -> None:
    """The irregular inputs of test_outputs_bag (gaps, a stale IMU, 4- to 1-wheel supports) with
    acceleration_envelope on, through the live node: its recording is evaluate's outputs bag,
    byte for byte, on every topic (the acceleration limits' bounds and edges included)."""
    bag = tmp_path / "irregular"
    write_irregular_output_bag_inputs(bag)
    params = tmp_path / "params.yaml"
    shipped = yaml.safe_load((Path(__file__).resolve().parents[2] / "config" / "stability_monitor.yaml").read_text())
    shipped["stability_monitor"]["ros__parameters"]["acceleration_envelope"] = True
    params.write_text(yaml.safe_dump(shipped))
    evaluate_bag(bag, tmp_path / "eval", params_file=params)
    rec = tmp_path / "rec"
    result = run_cli(["replay", bag, "--fast", "--with-node", "--params-file", params, "--record", rec], ros_env,
                     timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    _assert_recording_is_evaluates_bytes(rec, tmp_path / "eval" / "outputs")
    limits = rosbags_trees(rec)["/stability/acceleration_limits"]
    assert any(np.isfinite(tree["ax_max"]) for _, tree in limits)


def test_paced_replay_through_the_node_equals_evaluate(bags: dict[str, Path], tmp_path: Path,
                                                       ros_env: dict[str, str]) -> None:
    rec = tmp_path / "paced"
    start = time.monotonic()
    result = run_cli(["replay", bags["tiny"], "--rate", "4", "--with-node", "--record", rec], ros_env, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "101 of 101 cycles with a margin" in result.stdout
    assert time.monotonic() - start > 5.0 / 4  # paced: 5 s of stamps at 4x real time
    _check_recording(rec, "complete")
    offline = rosbags_trees(bags["eval_tiny"])
    assert_bags_close(offline_publication(offline), node_publication(rosbags_trees(rec)), tol=1e-9,
                      topics=sorted(offline))


def _recording_mcap(rec: Path) -> Path | None:
    """The MCAP file a recording writes from its start (OUT/OUT.mcap), once it exists."""
    path = rec / f"{rec.name}.mcap"
    return path if path.is_file() else None


def test_interrupted_replay_leaves_a_readable_recording(bags: dict[str, Path], tmp_path: Path,
                                                        ros_env: dict[str, str]) -> None:
    from rover_stability.bag.bag_io import read_inputs
    from rover_stability.bag.typestore import typestore
    from rover_stability.pipeline.monitor_settings import node_settings
    from rover_stability.pipeline.stability_pipeline import StabilityPipeline
    from rover_stability.results import messages as outputs

    rec = tmp_path / "cut"
    process = subprocess.Popen(cli_command("replay", bags["long"], "--fast", "--with-node",
                                           "--record", rec), env=ros_env, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        # wait until the recording has complete chunks on disk, readable while it is written
        deadline = time.monotonic() + 120
        prefix = 0
        while time.monotonic() < deadline and process.poll() is None:
            partial = _recording_mcap(rec)
            if partial is not None and (prefix := messages_in_stream(partial)) >= 50:
                assert not (rec / "metadata.yaml").exists()  # written at the end
                break
            time.sleep(0.2)
        assert process.poll() is None, process.communicate()
        assert prefix >= 50
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 130, stdout + stderr
    assert "interrupted (SIGINT)" in stdout
    assert _gone(_node_pid(stdout))
    assert [p.name for p in tmp_path.iterdir()] == ["cut"]
    _check_recording(rec, "interrupted (SIGINT)")
    recorded = rosbags_trees(rec)
    margins = recorded["/stability/margin"]
    assert prefix <= sum(len(v) for v in recorded.values())
    assert 10 < len(margins) < 2001
    by_mcap, _ = mcap_trees(rec)
    assert_bags_close(recorded, by_mcap, tol=0.0, topics=[t for t in recorded if t not in (MARKERS, DIAGNOSTICS)])
    assert dict(by_mcap[MARKERS]) == dict(recorded[MARKERS])
    # what was recorded is exactly the offline result of the same prefix of the bag
    last = max(t for t, _ in margins)
    inputs = read_inputs(bags["long"])
    settings = node_settings(overrides={"sync_policy": "stamp"})
    msgs = [m for m, b in zip(inputs.pipeline_messages(), inputs.messages) if b.stamp_ns <= last]
    cycles = StabilityPipeline(settings.rover, settings.pipeline).run_messages(msgs)
    stamps = [s for s in inputs.joint_stamps_ns() if s <= last]
    store = typestore()
    import msg_values

    expected: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    for i, (cycle, ns) in enumerate(zip(cycles, stamps)):
        for key, fields in outputs.cycle_fields(cycle, ns, "physical", sequence=i):
            topic, typename = outputs.OUTPUT_TOPICS[key]
            tree = msg_values.to_tree(store, typename, outputs.to_rosbags(store, typename, fields))
            expected.setdefault(topic, []).append((ns, tree))
    assert [t for t, _ in margins] == stamps
    numeric = [t for t in expected if t != "/stability/margin"]
    for topic in numeric:  # the cycle cut last may lack some numeric topics
        assert len(expected[topic]) - len(recorded.get(topic, [])) in (0, 1), topic
        expected[topic] = expected[topic][: len(recorded.get(topic, []))]
    assert_bags_close(offline_publication(expected), node_publication(recorded), tol=1e-9,
                      topics=sorted(expected))


@pytest.mark.slow  # ~15-25 s here: a node, a replay killed after its recording is well under way
def test_a_killed_recording_is_recovered_by_reindex(bags: dict[str, Path], tmp_path: Path,
                                                    ros_env: dict[str, str]) -> None:
    """SIGKILL of ``replay --with-node --fast --record OUT`` while it records: OUT is where the
    replay said, without metadata.yaml, unreadable by rosbags; ``reindex OUT`` recovers every
    message of its complete chunks (what the mcap package's stream reader finds in the cut file),
    after which AnyReader, the results table (one row per recovered margin) and ``report`` read it."""
    from rosbags.highlevel import AnyReader

    from rover_stability.bag.typestore import typestore
    from rover_stability.model.margins import LEVEL_NAMES
    from rover_stability.results.table import load_results

    rec = tmp_path / "killed"
    process = subprocess.Popen(cli_command("replay", bags["long"], "--fast", "--with-node",
                                           "--record", rec), env=ros_env, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        early = 0
        while time.monotonic() < deadline and process.poll() is None:
            mcap = _recording_mcap(rec)
            if mcap is not None and (early := messages_in_stream(mcap)) >= 50:
                break
            time.sleep(0.1)
        assert process.poll() is None and early >= 50, process.communicate()
        time.sleep(1.2)  # recording on: at least two more chunks (one every 0.5 s) reach the disk
        process.kill()
        stdout, _ = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == -signal.SIGKILL
    assert f"recording into {rec}" in stdout and f"rover-stability reindex {rec}" in stdout
    node = _node_pid(stdout)
    deadline = time.monotonic() + 15
    while not _gone(node) and time.monotonic() < deadline:  # the node follows its parent (PDEATHSIG)
        time.sleep(0.1)
    assert _gone(node)
    assert sorted(p.name for p in rec.iterdir()) == ["killed.mcap"]
    in_chunks = messages_in_stream(rec / "killed.mcap")
    assert in_chunks > early
    with pytest.raises(Exception):  # noqa: B017 - rosbags refuses it (no metadata.yaml, no footer)
        with AnyReader([rec], default_typestore=typestore()):
            pass
    result = cli_in_process(["reindex", rec])
    assert result.returncode == 0, result.stderr
    info = metadata(rec)
    assert info["message_count"] == in_chunks
    assert info["custom_data"]["rover_stability.recording_status"].startswith("recovered by reindex")
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts[MARKERS] > 0 and counts[DIAGNOSTICS] > 0
    with AnyReader([rec], default_typestore=typestore()) as reader:
        read = sum(1 for _ in reader.messages())
    assert read == in_chunks
    table = load_results(rec)
    assert len(table) == counts["/stability/margin"] > 5
    assert np.all(np.diff(table.t) > 0)
    assert np.all(np.isin(table.level, list(LEVEL_NAMES)))
    report = cli_in_process(["report", rec, "--out", tmp_path / "report"])
    assert report.returncode == 0, report.stderr
    assert f"| `{rec}` | {len(table)} (" in (tmp_path / "report" / "summary.md").read_text()  # its rows


def test_replay_without_a_node_fails_clearly(bags: dict[str, Path], tmp_path: Path,
                                             ros_env: dict[str, str]) -> None:
    result = run_cli(["replay", bags["tiny"], "--fast", "--record", tmp_path / "rec", "--startup-timeout", "1"],
                     ros_env, timeout=120)
    assert result.returncode == 1
    assert "no stability_monitor matched within 1 s" in result.stderr and "/joint_states" in result.stderr
    assert "Traceback" not in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_replay_refuses_bad_bags_and_an_existing_recording(bags: dict[str, Path], tmp_path: Path,
                                                           ros_env: dict[str, str]) -> None:
    no_js = write_bag_without(bags["tiny"], tmp_path / "no_js", drop_topic="/joint_states")
    result = run_cli(["replay", no_js, "--fast", "--with-node"], ros_env, timeout=120)
    assert result.returncode == 1
    assert str(no_js) in result.stderr and "/joint_states" in result.stderr
    existing = tmp_path / "existing"
    existing.mkdir()
    result = run_cli(["replay", bags["tiny"], "--fast", "--with-node", "--record", existing], ros_env, timeout=120)
    assert result.returncode == 1 and str(existing) in result.stderr and "exists" in result.stderr
    assert list(existing.iterdir()) == []


def test_demo_on_a_short_bag(bags: dict[str, Path], tmp_path: Path, ros_env: dict[str, str]) -> None:
    out = tmp_path / "demo"
    env = {**ros_env, "MPLBACKEND": "Agg", "MPLCONFIGDIR": str(tmp_path / "mpl")}
    result = run_cli(["demo", "--bag", bags["tiny"], "--out", out], env, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "largest difference 0" in result.stdout
    assert (out / "report" / "summary.md").is_file() and (out / "report" / "margins.png").is_file()
    assert (out / "recording" / "metadata.yaml").is_file() and (out / "evaluate" / "outputs.csv").is_file()
    summary = (out / "report" / "summary.md").read_text()
    assert "live node (replay)" in summary and "offline evaluate" in summary
    assert yaml.safe_load((out / "recording" / "metadata.yaml").read_text())
    # a second run replaces the previous demo output (what run_demo does first, in-process);
    # a foreign directory is never removed (the CLI refuses it before any work)
    demo._clear(out)
    assert [p.name for p in out.iterdir()] == [demo.MARKER]
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "precious.txt").write_text("x")
    refused = run_cli(["demo", "--bag", bags["tiny"], "--out", foreign], env, timeout=120)
    assert refused.returncode == 1 and "not a demo output" in refused.stderr
    assert (foreign / "precious.txt").is_file()
