"""A real stack's inputs (issue "Drop into a real rover stack"): no /terrain, the IMU where it is
mounted.

* evaluate on a thesis bag without /terrain (written here with rosbags) gives, through the support
  plane, the terrain-fed bag's normal forces and margins to 1e-6 on GG1 (flat) and GG9 (incline),
  and every margin message says which terrain source it used;
* a thesis bag whose IMU is rotated and offset on the platform (written here: orientation, rate and
  specific force of an IMU at r with axes R_PI, the lever-arm terms from the scenario's own
  angular motion, its angular acceleration as the documented backward difference of the gyro)
  evaluates, given the mounting, to the original outputs to 1e-9.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from bag_helpers import rosbags_trees, write_bag_without
from conftest import REPO_ROOT
from scipy.spatial.transform import Rotation

from rover_stability.bag.typestore import typestore
from rover_stability.cli import main as cli

#: Short windows of thesis scenarios (20 Hz, 301 samples), written by the test like test_evaluate's.
WINDOWS = {"case01_test1": (0.0, 15.0), "case04_test3": (110.0, 125.0), "case07_test2": (50.0, 65.0),
           "case08_test2": (95.0, 110.0)}
NUMERIC = ["fn_rf", "fn_rr", "fn_lf", "fn_lr", "margin_front", "margin_rear", "margin_left", "margin_right",
           "margin_min", "crit_front", "crit_rear", "crit_left", "crit_right", "mu_x", "mu_y", "mu_z"]


def short_bag(folder: Path, name: str) -> Path:
    from rover_stability.bag.thesis_bags import generate_bags

    start, end = WINDOWS[name]
    generate_bags(folder, rate_hz=20.0, names=[name], start=start, end=end)
    return folder / name


def params_file(path: Path, **overrides: Any) -> Path:
    doc = yaml.safe_load((REPO_ROOT / "config" / "stability_monitor.yaml").read_text())
    doc["stability_monitor"]["ros__parameters"].update(overrides)
    path.write_text(yaml.safe_dump(doc))
    return path


def evaluate(bag: Path, out: Path, params: Path | None = None) -> dict[str, np.ndarray]:
    """`rover-stability evaluate` in this process (the CLI's own entry point, no interpreter start)."""
    args = ["evaluate", str(bag), "--out", str(out)] + (["--params-file", str(params)] if params else [])
    assert cli.main(args) == 0
    with (out / "outputs.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    table = {k: np.array([math.nan if row[k] == "" else float(row[k]) for row in rows]) for k in NUMERIC}
    table["level"] = np.array([row["level"] for row in rows])
    return table


def assert_tables_close(a: dict[str, np.ndarray], b: dict[str, np.ndarray], tol: float) -> None:
    assert list(a["level"]) == list(b["level"])
    for k in NUMERIC:
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=tol, err_msg=k)


@pytest.mark.parametrize("name", ["case01_test1", "case04_test3", "case07_test2"])
def test_bag_without_terrain_evaluates_through_the_support_plane(name: str, tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    src = short_bag(tmp_path / "bags", name)
    topic_run = evaluate(src, tmp_path / "with_terrain", params_file(tmp_path / "topic.yaml", terrain_source="topic"))
    bare = write_bag_without(src, tmp_path / "bare", drop_topic="/terrain")
    plane_run = evaluate(bare, tmp_path / "support_plane")      # the shipped default: auto
    assert np.sum(plane_run["level"] != "UNKNOWN") > 290
    assert_tables_close(topic_run, plane_run, 1e-6)
    margins = rosbags_trees(tmp_path / "support_plane" / "outputs")["/stability/margin"]
    sources = {m["terrain_source"] for _, m in margins}
    assert sources <= {"support_plane", ""} and "support_plane" in sources
    margins = rosbags_trees(tmp_path / "with_terrain" / "outputs")["/stability/margin"]
    sources = {m["terrain_source"] for _, m in margins}
    assert sources <= {"topic", ""} and "topic" in sources
    # terrain_source topic refuses a bag without /terrain, naming the topic
    code = cli.main(["evaluate", str(bare), "--out", str(tmp_path / "refused"), "--params-file",
                     str(tmp_path / "topic.yaml")])
    assert code != 0 and "/terrain" in capsys.readouterr().err


def _mounted_imu_bag(src: Path, dst: Path, xyz: np.ndarray, rpy: np.ndarray) -> Path:
    """A copy of `src` whose /imu/data is that of an IMU at xyz (m) with axes R_PI = Rz Ry Rx(rpy)."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    store = typestore()
    R_pi = Rotation.from_euler("ZYX", rpy[::-1])
    prev: tuple[int, np.ndarray] | None = None
    with Reader(src) as reader, Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store) for c in reader.connections}
        for c, t, raw in reader.messages():
            if c.topic == "/imu/data":
                msg = store.deserialize_cdr(raw, c.msgtype)
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec      # int ns, as the pipeline
                o = msg.orientation
                R_wp = Rotation.from_quat([o.x, o.y, o.z, o.w])
                w_p = np.array([msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z])
                f_p = np.array([msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z])
                w_world = R_wp.apply(w_p)
                wd_world = np.zeros(3) if prev is None else (w_world - prev[1]) / ((stamp - prev[0]) * 1e-9)
                prev = (stamp, w_world)
                wd_p = R_wp.inv().apply(wd_world)
                f_imu = f_p + np.cross(wd_p, xyz) + np.cross(w_p, np.cross(w_p, xyz))
                q = (R_wp * R_pi).as_quat()
                msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = (float(v) for v in q)
                w_i, f_i = R_pi.inv().apply(w_p), R_pi.inv().apply(f_imu)
                msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (float(v) for v in w_i)
                (msg.linear_acceleration.x, msg.linear_acceleration.y,
                 msg.linear_acceleration.z) = (float(v) for v in f_i)
                msg.header.frame_id = "imu_link"
                raw = store.serialize_cdr(msg, c.msgtype)
            writer.write(conns[c.id], t, raw)
    return dst


def test_mounted_imu_round_trip(tmp_path: Path) -> None:
    """Case 8 test 2 (flat, then a 30 deg incline: the platform pitches at up to 0.45 rad/s, so the
    lever arm matters)."""
    src = short_bag(tmp_path / "bags", "case08_test2")
    xyz, rpy = np.array([0.12, -0.07, 0.05]), np.array([0.3, -0.5, 2.0])
    original = evaluate(src, tmp_path / "original")
    mounted = _mounted_imu_bag(src, tmp_path / "mounted", xyz, rpy)
    wrong = evaluate(mounted, tmp_path / "unmounted")
    mine = evaluate(mounted, tmp_path / "mounted_eval", params_file(
        tmp_path / "mount.yaml", imu_mounting_xyz=[float(v) for v in xyz], imu_mounting_rpy=[float(v) for v in rpy]))
    assert_tables_close(original, mine, 1e-9)
    # the test has teeth: without the mounting the outputs are far off
    known = (wrong["level"] != "UNKNOWN") & (original["level"] != "UNKNOWN")
    assert np.nanmax(np.abs(wrong["fn_rf"][known] - original["fn_rf"][known])) > 1.0
    # and the lever arm alone matters (same rotation, no offset: not the original)
    no_offset = evaluate(mounted, tmp_path / "no_offset", params_file(
        tmp_path / "rot.yaml", imu_mounting_xyz=[0.0, 0.0, 0.0], imu_mounting_rpy=[float(v) for v in rpy]))
    assert np.nanmax(np.abs(no_offset["fn_rf"] - original["fn_rf"])) > 1e-6
