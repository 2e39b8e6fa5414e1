"""``rover-stability replay`` through a live ``stability_monitor`` over real DDS (localhost, the
test's own ROS_DOMAIN_ID), the incremental recording, interruption, errors, and the demo.

The recorded outputs of the live node (sync_policy stamp) must equal evaluate's offline outputs
for the same bag to 1e-9. Bags are short slices of Example 1 to keep the runtime moderate.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from bag_helpers import (
    CLI,
    assert_bags_close,
    mcap_trees,
    metadata,
    node_publication,
    offline_publication,
    rosbags_trees,
    run_cli,
    write_bag_without,
)

from rover_stability.bag.thesis_bags import generate_bags
from rover_stability.tools import demo
from rover_stability.tools.evaluate import evaluate_bag

SCENARIO = "case04_test3"
RATE = 20.0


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
    _check_recording(rec, "complete")
    recorded = rosbags_trees(rec)
    offline = rosbags_trees(bags["eval_short"])
    # every topic, the peer criteria and UniversalMoment's attitude included
    assert {"/stability/criteria", "/stability/universal_moment"} <= set(recorded)
    assert len(recorded["/stability/criteria"]) == 200
    assert all(set(tree["attitude"]) == {"x", "y", "z"} for _, tree in recorded["/stability/universal_moment"])
    assert_bags_close(offline_publication(offline), node_publication(recorded), tol=1e-9)
    # evaluate's CSV (attitude, peer criteria, time to tip) equals the recording read as a table
    from rover_stability.results.table import load_results, read_csv

    table = read_csv(bags["eval_short"].parent / "outputs.csv")
    live = load_results(rec)
    assert live.columns == table.columns and np.array_equal(live.level, table.level)
    for name in ("roll", "pitch", "yaw", "margin_min", "fasm_min", "ssm_min", "nesm_min", "dsm_min", "time_to_tip"):
        np.testing.assert_allclose(live.column(name), table.column(name), atol=1e-9, rtol=0, err_msg=name)
    # log time = header stamp, and the independent reader agrees
    for items in recorded.values():
        for logtime, tree in items:
            assert logtime == tree["header"]["stamp"]["sec"] * 10**9 + tree["header"]["stamp"]["nanosec"]
    by_mcap, channels = mcap_trees(rec)
    assert set(channels) == set(recorded)
    assert_bags_close(recorded, by_mcap, tol=0.0)


def test_paced_replay_through_the_node_equals_evaluate(bags: dict[str, Path], tmp_path: Path,
                                                       ros_env: dict[str, str]) -> None:
    rec = tmp_path / "paced"
    start = time.monotonic()
    result = run_cli(["replay", bags["tiny"], "--rate", "4", "--with-node", "--record", rec], ros_env, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "101 of 101 cycles with a margin" in result.stdout
    assert time.monotonic() - start > 5.0 / 4  # paced: 5 s of stamps at 4x real time
    _check_recording(rec, "complete")
    assert_bags_close(offline_publication(rosbags_trees(bags["eval_tiny"])), node_publication(rosbags_trees(rec)),
                      tol=1e-9)


def _partial_mcap(parent: Path, name: str) -> Path | None:
    found = sorted(parent.glob(f".{name}.partial-*/{name}/{name}.mcap"))
    return found[0] if found else None


def _messages_in_prefix(path: Path) -> int:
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
        except (McapError, EOFError, ValueError):  # the file ends inside the chunk being written
            pass
    return count


def test_interrupted_replay_leaves_a_readable_recording(bags: dict[str, Path], tmp_path: Path,
                                                        ros_env: dict[str, str]) -> None:
    from rover_stability.bag.bag_io import read_inputs
    from rover_stability.bag.typestore import typestore
    from rover_stability.pipeline.monitor_settings import node_settings
    from rover_stability.pipeline.stability_pipeline import StabilityPipeline
    from rover_stability.results import messages as outputs

    rec = tmp_path / "cut"
    process = subprocess.Popen([sys.executable, "-c", CLI, "replay", str(bags["long"]), "--fast", "--with-node",
                                "--record", str(rec)], env=ros_env, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        # wait until the recording has complete chunks on disk, readable while it is written
        deadline = time.monotonic() + 120
        prefix = 0
        while time.monotonic() < deadline and process.poll() is None:
            partial = _partial_mcap(tmp_path, "cut")
            if partial is not None and (prefix := _messages_in_prefix(partial)) >= 50:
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
    assert not list(tmp_path.glob(".cut.partial-*"))
    _check_recording(rec, "interrupted (SIGINT)")
    recorded = rosbags_trees(rec)
    margins = recorded["/stability/margin"]
    assert prefix <= sum(len(v) for v in recorded.values())
    assert 10 < len(margins) < 2001
    by_mcap, _ = mcap_trees(rec)
    assert_bags_close(recorded, by_mcap, tol=0.0)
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
    assert_bags_close(offline_publication(expected), node_publication(recorded), tol=1e-9)


def test_replay_without_a_node_fails_clearly(bags: dict[str, Path], tmp_path: Path,
                                             ros_env: dict[str, str]) -> None:
    result = run_cli(["replay", bags["tiny"], "--fast", "--record", tmp_path / "rec", "--startup-timeout", "3"],
                     ros_env, timeout=120)
    assert result.returncode == 1
    assert "no stability_monitor matched within 3 s" in result.stderr and "/joint_states" in result.stderr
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
