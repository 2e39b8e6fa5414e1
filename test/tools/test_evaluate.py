"""``rover-stability evaluate``: scenario -> bag -> evaluate round trip, the outputs bag, the
CycleResult -> message mapping shared with the node, and bad input.

The reference is computed here without the bag: the scenario series' samples go straight into
a StabilityPipeline (configured from config/stability_monitor.yaml with the node's own
parameter validation), and the model inputs it formed are evaluated in ONE batch by
RoverModel.evaluate; the CSV must equal that to 1e-9.
"""

from __future__ import annotations

import csv
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from bag_helpers import cli_in_process, copy_bag, corrupt, metadata, rosbags_trees, truncate, write_bag_without
from conftest import REPO_ROOT

from rover_stability.bag.thesis_bags import generate_bags, slice_series
from rover_stability.criteria.peer_criteria import TimeToTipConfig, criteria, support_from_hint
from rover_stability.criteria.reference.time_to_tip import TimeToTip
from rover_stability.model.frames import EDGES, JOINTS
from rover_stability.model.margins import LEVEL_NAMES, UNKNOWN
from rover_stability.model.rover_model import ModelInput, RoverModel
from rover_stability.model.rover_parameters import load_params
from rover_stability.pipeline.stability_pipeline import StabilityPipeline
from rover_stability.scenarios.thesis_scenarios import generate, get_scenario

EPOCH_NS = 1_700_000_000 * 10**9
RATE = 20.0
#: Example 1 (case 4, test 3): WARN, ALARM at 113.5 s and the rear wheels lifting off at 123 s.
SCENARIO, START, END = "case04_test3", 110.0, 125.0
COLUMNS = ("t,roll,pitch,yaw,fn_rf,fn_rr,fn_lf,fn_lr,contact_rf,contact_rr,contact_lf,contact_lr,mu_x,mu_y,"
           "mu_z,crit_front,crit_rear,crit_left,crit_right,margin_front,margin_rear,margin_left,margin_right,"
           "margin_min,level").split(",")
#: Appended after the contract's columns by the peer-criteria issue, in this order.
APPENDED = ["fasm_min", "ssm_min", "nesm_min", "dsm_min", "time_to_tip", "support", "margin_min_edge", "tipping",
            "ax_min", "ax_max", "ay_min", "ay_max"]
#: The support polygon's edges in their documented order (docs/CONTRACT.md), typed out again.
EDGE_PAIR_NAMES = ("rf-lf", "rr-lr", "lf-lr", "rf-rr", "rf-lr", "rr-lf")
OUTPUT_TYPES = {"/stability/normal_forces": "rover_stability_msgs/msg/NormalForces",
                "/stability/universal_moment": "rover_stability_msgs/msg/UniversalMoment",
                "/stability/critical_moments": "rover_stability_msgs/msg/CriticalMoments",
                "/stability/margin": "rover_stability_msgs/msg/StabilityMargin",
                "/stability/joint_torques": "sensor_msgs/msg/JointState",
                "/stability/criteria": "rover_stability_msgs/msg/StabilityCriteria",
                "/stability/acceleration_limits": "rover_stability_msgs/msg/AccelerationLimits"}
#: Topics with one message per cycle (UNKNOWN cycles too).
EVERY_CYCLE = ("/stability/margin", "/stability/acceleration_limits")


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("bags") / "short"
    generate_bags(folder, rate_hz=RATE, names=[SCENARIO], start=START, end=END)
    return folder / SCENARIO


def node_params(**overrides: Any) -> Any:
    """The node's settings from config/stability_monitor.yaml (its validation, not evaluate's)."""
    from rover_stability.pipeline.monitor_settings import SPECS, settings_from_values

    values = {s.name: s.default for s in SPECS}
    values.update(envelope_params()["stability_monitor"]["ros__parameters"])
    values.update(overrides)
    return settings_from_values(values)


def envelope_params() -> dict[str, Any]:
    """config/stability_monitor.yaml with the acceleration envelope on (as a supervisor's monitor
    runs; off by default): the params file of this module's evaluate runs."""
    doc = yaml.safe_load((REPO_ROOT / "config" / "stability_monitor.yaml").read_text())
    doc["stability_monitor"]["ros__parameters"]["acceleration_envelope"] = True
    return doc


def series_messages(series: Any) -> tuple[list[tuple[str, int, dict[str, Any]]], list[int]]:
    """Pipeline messages straight from the scenario series (no bag), and the joint stamps (ns)."""
    msgs: list[tuple[str, int, dict[str, Any]]] = []
    stamps = []
    for k, t in enumerate(series.t):
        ns = EPOCH_NS + int(round(t * 1e9))
        s = ns
        msgs.append(("imu", s, {"orientation_xyzw": series.imu_orientation[k].tolist(),
                                "orientation_covariance0": 1e-6,
                                "angular_velocity_body": series.imu_angular_velocity[k].tolist(),
                                "linear_acceleration_body": series.imu_linear_acceleration[k].tolist()}))
        msgs.append(("terrain", s, {"ground_height": series.ground_height[k], "slope_longitudinal":
                                    series.slope_longitudinal[k], "slope_lateral": series.slope_lateral[k],
                                    "contact_hint": series.contact_hint[k]}))
        msgs.append(("joint_states", s, {"names": list(JOINTS), "position": series.joint_position[k],
                                         "velocity": series.joint_velocity[k]}))
        stamps.append(ns)
    return msgs, stamps


def read_csv_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def cell(text: str) -> float:
    return math.nan if text == "" else float(text)


@pytest.fixture(scope="module")
def evaluated(short_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:

    out = tmp_path_factory.mktemp("eval") / "ex1"
    params = out.parent / "envelope.yaml"
    params.write_text(yaml.safe_dump(envelope_params()))
    result = cli_in_process(["evaluate", short_bag, "--out", out, "--params-file", params])
    assert result.returncode == 0, result.stdout + result.stderr
    assert "301 cycles" in result.stdout
    return out


# --- round trip -------------------------------------------------------------------------------
def test_csv_equals_the_batch_model_on_the_scenario_inputs(evaluated: Path) -> None:
    settings = node_params()
    spec = get_scenario(4, 3)
    series = slice_series(generate(spec, load_params(), RATE), START, END)
    msgs, stamps = series_messages(series)
    cycles = StabilityPipeline(settings.rover, settings.pipeline).run_messages(msgs)
    assert len(cycles) == len(series.t) == 301

    header, rows = read_csv_rows(evaluated / "outputs.csv")
    assert header == COLUMNS + APPENDED       # the contract's columns, then the appended ones in order
    assert len(rows) == len(cycles)
    col = {name: i for i, name in enumerate(header)}
    # t: s since the bag's first stamp, exact multiples of the sample period
    assert [float(r[col["t"]]) for r in rows] == [(ns - stamps[0]) / 1e9 for ns in stamps]
    assert [r[col["level"]] for r in rows] == [LEVEL_NAMES[c.level] for c in cycles]
    # the first cycle has no joint acceleration yet: UNKNOWN, numeric cells empty
    assert cycles[0].level == UNKNOWN and "estimating joint accelerations" in cycles[0].reason
    assert rows[0][col["level"]] == "UNKNOWN"
    assert all(v == "" for name, v in zip(header, rows[0]) if name not in ("t", "level"))
    known = [i for i, c in enumerate(cycles) if c.level != UNKNOWN]
    assert known == list(range(1, 301))
    levels = {r[col["level"]] for r in rows}
    assert {"WARN", "ALARM"} <= levels  # the example gets to the rear wheels' lift-off
    # Example 1's printed event (docs/thesis_comparison.md): the thesis's braking rover lifts its
    # rear wheels from t = 123 s; the physical (accelerating) rover lifts its FRONT wheels then.
    t_bag = [START + float(r[col["t"]]) for r in rows]
    for wheel, lifts in (("rf", True), ("lf", True), ("rr", False), ("lr", False)):
        off = [t for t, r in zip(t_bag, rows) if r[col[f"contact_{wheel}"]] == "0"]
        if lifts:
            assert off and abs(off[0] - 123.0) <= 1.0 / RATE + 1e-9, (wheel, off[:1])
            assert all(t >= off[0] for t in off) and off[-1] == pytest.approx(END), wheel
        else:
            assert not off, wheel

    # the pipeline fed the model the scenario's own attitude, rates and acceleration
    for i in known:
        inp = cycles[i].model_input
        assert inp is not None
        np.testing.assert_array_equal(inp.joint_position[0], series.joint_position[i])
        np.testing.assert_allclose(inp.attitude[0], series.attitude[i], atol=1e-9, rtol=0)
        np.testing.assert_allclose(inp.angular_velocity[0], series.angular_velocity[i], atol=1e-9, rtol=0)
        np.testing.assert_allclose(inp.linear_acceleration[0], series.linear_acceleration[i], atol=1e-9, rtol=0)

    batch = RoverModel(settings.rover, settings.pipeline.convention).evaluate(
        ModelInput.concatenate([cycles[i].model_input for i in known]))
    expected = {
        "roll": batch.attitude[:, 0], "pitch": batch.attitude[:, 1], "yaw": batch.attitude[:, 2],
        **{f"fn_{w}": batch.normal_force[:, k] for k, w in enumerate(("rf", "rr", "lf", "lr"))},
        **{f"contact_{w}": batch.in_contact[:, k].astype(float) for k, w in enumerate(("rf", "rr", "lf", "lr"))},
        "mu_x": batch.universal_moment[:, 0], "mu_y": batch.universal_moment[:, 1],
        "mu_z": batch.universal_moment[:, 2],
        **{f"crit_{e}": batch.critical_moments[:, k] for k, e in enumerate(("front", "rear", "left", "right"))},
        **{f"margin_{e}": batch.margin[:, k] for k, e in enumerate(("front", "rear", "left", "right"))},
        "margin_min": batch.margin_min,
    }
    # the appended columns: the peer criteria of the batch output (support: the wheels not known
    # to be off the ground) and the time to tip of the batch's thesis margin series
    inp = ModelInput.concatenate([cycles[i].model_input for i in known])
    peers = criteria(batch, support_from_hint(inp.contact_hint))
    seconds = np.array([cycles[i].stamp for i in known])
    ttt = TimeToTip(TimeToTipConfig()).run(seconds, batch.margin_min_per_weight)
    expected.update(fasm_min=peers.force_angle_min, ssm_min=peers.static_margin_min,
                    nesm_min=peers.energy_margin_min, dsm_min=peers.dynamic_margin_min)
    for name, values in expected.items():
        got = np.array([cell(rows[i][col[name]]) for i in known])
        np.testing.assert_allclose(got, values, atol=1e-9, rtol=0, err_msg=name)
    # the support columns: every wheel hinted in contact, the batch's minimum edge and tipping flag
    assert {rows[i][col["support"]] for i in known} == {"rf+rr+lf+lr"}
    assert [rows[i][col["margin_min_edge"]] for i in known] == [EDGE_PAIR_NAMES[k] for k in batch.margin_min_edge]
    assert [rows[i][col["tipping"]] for i in known] == ["1" if x else "0" for x in batch.tipping]
    assert batch.tipping.any() and not batch.tipping.all()
    # time_to_tip: empty on a known row = no crossing predicted (+inf); else the prediction
    cells = [rows[i][col["time_to_tip"]] for i in known]
    assert [c == "" for c in cells] == list(np.isinf(ttt))
    finite = np.isfinite(ttt)
    assert finite.any() and (~finite).any() and np.any(ttt == 0.0)
    np.testing.assert_allclose([float(c) for c in np.array(cells)[finite]], ttt[finite], atol=1e-9, rtol=0)
    # the envelope columns: on the model, with the platform acceleration's x (y) set to a bound
    # (the other components as measured), margin_min/W is level_alarm; inside, above it
    alarm = settings.pipeline.levels.alarm
    model = RoverModel(settings.rover, settings.pipeline.convention)
    checked = 0
    for i in known[::25]:
        inp_i = cycles[i].model_input
        a0 = np.array(inp_i.linear_acceleration[0])
        g0 = float(model.step(inp_i).margin_min_per_weight[0])
        for axis, (lo_name, hi_name) in enumerate((("ax_min", "ax_max"), ("ay_min", "ay_max"))):
            lo, hi = cell(rows[i][col[lo_name]]), cell(rows[i][col[hi_name]])
            if g0 > alarm:
                assert lo < a0[axis] < hi, (i, lo_name)
            for bound in (lo, hi):
                if math.isfinite(bound):
                    a = a0.copy()
                    a[axis] = bound
                    m = float(model.step(replace(inp_i, linear_acceleration=a[None, :])).margin_min_per_weight[0])
                    assert m == pytest.approx(alarm, abs=1e-7), (i, lo_name, bound)
                    checked += 1
    assert checked >= 10
    assert all(rows[0][col[c]] == "" for c in ("ax_min", "ax_max", "ay_min", "ay_max"))   # UNKNOWN row
    # loss of contact shows in the CSV: some wheel loses contact in the window
    assert min(min(cell(rows[i][col[f"contact_{w}"]]) for i in known) for w in ("rf", "rr", "lf", "lr")) == 0.0


def test_outputs_bag_holds_the_node_topics(evaluated: Path, short_bag: Path) -> None:
    trees = rosbags_trees(evaluated / "outputs")
    info = metadata(evaluated / "outputs")
    assert info["storage_identifier"] == "mcap" and info["version"] == 9
    types = {t["topic_metadata"]["name"]: t["topic_metadata"]["type"] for t in info["topics_with_message_count"]}
    assert types == OUTPUT_TYPES
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]
           for t in info["topics_with_message_count"]}
    assert (qos["/stability/margin"]["durability"], qos["/stability/margin"]["depth"]) == ("transient_local", 1)
    assert qos["/stability/normal_forces"]["reliability"] == "reliable"
    limits_qos = qos["/stability/acceleration_limits"]
    assert (limits_qos["reliability"], limits_qos["durability"], limits_qos["depth"]) == (
        "reliable", "transient_local", 1)
    joint_stamps = [t for t, _ in rosbags_trees(short_bag)["/joint_states"]]
    margins = trees["/stability/margin"]
    assert [t for t, _ in margins] == joint_stamps  # one margin per cycle, log time = header stamp
    for logtime, tree in margins:
        assert tree["header"]["stamp"]["sec"] * 10**9 + tree["header"]["stamp"]["nanosec"] == logtime
        assert tree["header"]["frame_id"] == "base_stabilized"
        assert tree["criterion"] == "thesis_moment" and tree["convention"] == "physical"
    first = margins[0][1]
    assert first["level"] == UNKNOWN and all(math.isnan(v) for v in first["margin"]) and first["min_edge_name"] == ""
    for topic in OUTPUT_TYPES:
        if topic not in EVERY_CYCLE:
            assert [t for t, _ in trees[topic]] == joint_stamps[1:], topic  # known cycles only
    limits = trees["/stability/acceleration_limits"]
    assert [t for t, _ in limits] == joint_stamps and math.isnan(limits[0][1]["ax_max"])
    header, rows = read_csv_rows(evaluated / "outputs.csv")
    col = {name: i for i, name in enumerate(header)}
    for (_, m), row in zip(margins[1:], rows[1:]):
        assert m["margin"] == [float(row[col[f"margin_{e}"]]) for e in ("front", "rear", "left", "right")]
        assert LEVEL_NAMES[m["level"]] == row[col["level"]]
    for (_, lim), row in zip(limits[1:], rows[1:]):
        names = ("ax_min", "ax_max", "ay_min", "ay_max")
        np.testing.assert_array_equal([lim[c] for c in names], [cell(row[col[c]]) for c in names])
        assert lim["ax_max_edge"] in (*EDGES, "") and lim["level"] == 0.02
    for (_, nf), row in zip(trees["/stability/normal_forces"], rows[1:]):
        assert nf["normal_force"] == [float(row[col[f"fn_{w}"]]) for w in ("rf", "rr", "lf", "lr")]
    jt = trees["/stability/joint_torques"][0][1]
    assert jt["name"] == list(JOINTS) and len(jt["effort"]) == 12 and jt["position"] == [] == jt["velocity"]
    # the attitude in UniversalMoment, the peer criteria and the time to tip, as in the CSV
    for (_, um), row in zip(trees["/stability/universal_moment"], rows[1:]):
        assert [um["attitude"][k] for k in "xyz"] == [float(row[col[c]]) for c in ("roll", "pitch", "yaw")]
    for (_, m), (_, cr), row in zip(margins[1:], trees["/stability/criteria"], rows[1:]):
        assert cr["header"] == m["header"]
        assert [cr["force_angle_min"], cr["static_margin_min"], cr["energy_margin_min"],
                cr["dynamic_margin_min"]] == [float(row[col[c]]) for c in APPENDED[:4]]
        assert min(cr["static_margin"]) == cr["static_margin_min"] and len(cr["dynamic_margin"]) == 4
        ttt = math.inf if row[col["time_to_tip"]] == "" else float(row[col["time_to_tip"]])
        assert cr["time_to_tip"] == m["time_to_tip"] == ttt
    assert math.isnan(first["time_to_tip"])


def test_output_fields_are_what_the_node_publishes(short_bag: Path) -> None:
    """outputs.py (shared by evaluate) gives the messages the node publishes: the node's bytes
    for a cycle (its engine's messages through ros/conversions.OutputEncoder) are rosbags'
    serialisation of outputs.cycle_fields, in the same order, and carry the cycle's values."""
    import msg_values

    from rover_stability.bag.bag_io import read_inputs
    from rover_stability.bag.typestore import typestore
    from rover_stability.results import messages as outputs
    from rover_stability.ros.conversions import OutputEncoder
    from rover_stability.ros.pipeline_engine import PipelineEngine

    store = typestore()
    settings = node_params(criterion="dynamic_margin")
    inputs = read_inputs(short_bag)
    cycles = StabilityPipeline(settings.rover, settings.pipeline).run_messages(inputs.pipeline_messages()[:30])
    stamps = inputs.joint_stamps_ns()
    assert cycles[0].output is None and cycles[5].output is not None
    encoder = OutputEncoder(store)
    engine = PipelineEngine(settings)
    for cycle, ns in zip(cycles[:10], stamps):
        assert cycle.stamp_ns == ns
        published = encoder.encode_values(engine.outputs([cycle]), "base_stabilized")
        node_msgs = {key: store.deserialize_cdr(data, outputs.OUTPUT_TOPICS[key][1]) for key, data in published}
        ours = dict(outputs.cycle_fields(cycle, ns, "physical", JOINTS, "base_stabilized", "dynamic_margin"))
        assert [key for key, _ in published] == list(ours)   # the node publishes in the same order
        assert list(ours)[-1] == "margin"  # published last
        if cycle.output is not None:
            assert list(ours) == list(outputs.OUTPUT_TOPICS)   # every topic, criteria included
            assert ours["universal_moment"]["attitude"] == dict(zip("xyz", cycle.output.attitude[0].tolist()))
        assert ours["margin"]["criterion"] == "dynamic_margin"
        # the mapping itself, against the cycle (not only serialiser against serialiser)
        margin = node_msgs["margin"]
        assert (margin.level, margin.reason) == (cycle.level, cycle.reason)
        assert (margin.header.stamp.sec * 10**9 + margin.header.stamp.nanosec, margin.header.frame_id) == \
            (ns, "base_stabilized")
        if cycle.output is None:
            assert all(math.isnan(x) for x in margin.margin) and math.isnan(margin.margin_min)
            assert math.isnan(node_msgs["acceleration_limits"].ax_max)
        else:
            out = cycle.output
            np.testing.assert_array_equal(node_msgs["normal_forces"].normal_force, out.normal_force[0])
            np.testing.assert_array_equal(margin.margin, out.margin[0])
            assert margin.margin_min == out.margin_min[0]
            assert margin.min_edge_name == EDGES[int(out.min_edge[0])]
            np.testing.assert_array_equal(node_msgs["joint_torques"].effort, out.joint_torques[0])
            lim, env = node_msgs["acceleration_limits"], cycle.envelope
            if env is None:                                  # the envelope is off by default
                assert math.isnan(lim.ax_max) and lim.ax_max_edge == ""
            else:
                assert (lim.ax_min, lim.ax_max, lim.ay_min, lim.ay_max) == (env.x.lo, env.x.hi, env.y.lo, env.y.hi)
                assert lim.ax_max_edge == (EDGES[env.x.edge_hi] if env.x.edge_hi >= 0 else "")
        for key, data in published:
            typename = outputs.OUTPUT_TOPICS[key][1]
            rosbags_msg = outputs.to_rosbags(store, typename, ours[key])
            assert data == bytes(store.serialize_cdr(rosbags_msg, typename)), key    # byte for byte
            rclpy_msg = msg_values.fill_message(msg_values.rclpy_class(typename)(), ours[key])
            msg_values.assert_equal_trees(msg_values.to_tree(store, typename, node_msgs[key]),
                                          msg_values.to_tree(store, typename, rclpy_msg), f"rclpy {key}")


def test_thesis_convention(short_bag: Path, evaluated: Path, tmp_path: Path) -> None:
    result = cli_in_process(["evaluate", short_bag, "--out", tmp_path / "thesis", "--convention", "thesis"])
    assert result.returncode == 0, result.stderr
    assert "convention thesis" in result.stdout
    margins = rosbags_trees(tmp_path / "thesis" / "outputs")["/stability/margin"]
    assert {m["convention"] for _, m in margins} == {"thesis"}
    _, physical = read_csv_rows(evaluated / "outputs.csv")
    _, thesis = read_csv_rows(tmp_path / "thesis" / "outputs.csv")
    assert len(thesis) == len(physical)
    assert any(a != b for ra, rb in zip(physical[1:], thesis[1:]) for a, b in zip(ra[1:-1], rb[1:-1]))


# --- bad input ----------------------------------------------------------------------------------
def _fails(args: list[Any], env: dict[str, str], *needles: str) -> str:
    del env                                   # in-process: the error paths start no process
    result = cli_in_process(args)
    assert result.returncode != 0, result.stdout
    for needle in needles:
        assert needle in result.stderr, (needle, result.stderr)
    assert "Traceback" not in result.stderr
    return result.stderr


def _nothing_left(parent: Path, name: str) -> None:
    assert not (parent / name).exists()
    assert not [p for p in parent.iterdir() if p.name.startswith(f".{name}.partial")]


def test_existing_output_directory_is_refused(short_bag: Path, tmp_path: Path, ros_env: dict[str, str]) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    _fails(["evaluate", short_bag, "--out", out], ros_env, str(out), "exists")
    assert [p.name for p in out.iterdir()] == ["mine.txt"]
    _fails(["evaluate", "--out", tmp_path / "x"], ros_env, "BAG")


@pytest.mark.parametrize("damage", ["truncated", "corrupted", "no_imu", "unknown_type", "not_a_bag"])
def test_bad_bags_name_the_file_and_topic(damage: str, short_bag: Path, tmp_path: Path,
                                          ros_env: dict[str, str]) -> None:
    bag = tmp_path / damage
    needles = [str(bag)]
    if damage == "truncated":
        truncate(copy_bag(short_bag, bag))
        needles.append(f"{SCENARIO}.mcap")
    elif damage == "corrupted":
        corrupt(copy_bag(short_bag, bag), 0.3, 5000)
        needles.append(f"{SCENARIO}.mcap")
    elif damage == "no_imu":       # a bag without /terrain evaluates (terrain_source auto): test_stack_inputs
        write_bag_without(short_bag, bag, drop_topic="/imu/data")
        needles += ["/imu/data", "sensor_msgs/msg/Imu"]
    elif damage == "unknown_type":
        write_bag_without(short_bag, bag, rename_type=("/imu/data", "acme_msgs/msg/Imu"))
        needles += ["/imu/data", "acme_msgs/msg/Imu"]
    else:
        bag.mkdir()
        (bag / "notes.txt").write_text("no bag here")
        needles.append("metadata.yaml")
    _fails(["evaluate", bag, "--out", tmp_path / "result"], ros_env, *needles)
    _nothing_left(tmp_path, "result")
