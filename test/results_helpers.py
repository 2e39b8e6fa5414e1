"""Shared helpers for the results/report tests: real model outputs (thesis Example 1 = scenario
case 4 test 3) and an output bag written here with rosbags, independently of the product's code
that reads it."""
from __future__ import annotations

import csv
import functools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Optional

import numpy as np
from model_helpers import params, run

from rover_stability.model.frames import EDGES
from rover_stability.model.margins import LEVEL_NAMES, UNKNOWN
from rover_stability.model.rover_model import ModelOutput, RoverModel
from rover_stability.results.table import ResultTable, table_from_model

#: docs/CONTRACT.md's results columns, typed out again on purpose (the test's own copy).
CONTRACT_COLUMNS = [
    "t", "roll", "pitch", "yaw", "fn_rf", "fn_rr", "fn_lf", "fn_lr", "contact_rf", "contact_rr",
    "contact_lf", "contact_lr", "mu_x", "mu_y", "mu_z", "crit_front", "crit_rear", "crit_left",
    "crit_right", "margin_front", "margin_rear", "margin_left", "margin_right", "margin_min", "level",
]
#: The support polygon's edge names in their documented order (docs/CONTRACT.md), typed out again.
EDGE_PAIR_NAMES = ("rf-lf", "rr-lr", "lf-lr", "rf-rr", "rf-lr", "rr-lf")
#: The columns issue 11 appends (docs/CONTRACT.md), typed out again.
SUPPORT_COLUMNS = ["support", "margin_min_edge", "tipping"]
STAMP0_NS = 1_700_000_000_250_000_000  # absolute stamp of t = 0 in the bags written here
CRITERIA_TYPE = "rover_stability_msgs/msg/StabilityCriteria"


@functools.cache
def example1(convention: str, rate: float = 1.0) -> tuple[np.ndarray, ModelOutput, np.ndarray]:
    """(t, ModelOutput, levels) of scenario case 4 test 3 (thesis Example 1, 5 m/s^2)."""
    series, out = run(4, 3, convention, rate)
    levels = RoverModel(params(), convention).levels(series.t, out)
    return series.t, out, levels


def example1_table(convention: str, unknown_rows: Sequence[int] = (), rate: float = 1.0) -> tuple[
        ResultTable, ModelOutput, np.ndarray]:
    """The table of Example 1, with the given rows forced UNKNOWN; also the output and levels."""
    t, out, levels = example1(convention, rate)
    levels = levels.copy()
    levels[list(unknown_rows)] = UNKNOWN
    return table_from_model(t, out, levels, name=f"example1_{convention}"), out, levels


# --- writing an output bag with rosbags --------------------------------------------------------
def _header(store: Any, stamp_ns: int) -> Any:
    time_cls = store.types["builtin_interfaces/msg/Time"]
    header_cls = store.types["std_msgs/msg/Header"]
    return header_cls(stamp=time_cls(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000),
                      frame_id="base_link_level")


def _vector(store: Any, v: np.ndarray) -> Any:
    return store.types["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _margin_msg(store: Any, out: ModelOutput, i: int, level: int, stamp_ns: int, convention: str) -> Any:
    cls = store.types["rover_stability_msgs/msg/StabilityMargin"]
    known = level != UNKNOWN
    nan4 = np.full(4, np.nan)
    edge = int(out.min_edge[i])
    present = ~np.isnan(out.edge_margin[i])
    names = [n for n, p in zip(EDGE_PAIR_NAMES, present) if p] if known else []
    return cls(
        header=_header(store, stamp_ns),
        margin=np.array(out.margin[i], dtype=np.float64) if known else nan4,
        margin_per_weight=np.array(out.margin_per_weight[i], dtype=np.float64) if known else nan4,
        margin_min=float(out.margin_min[i]) if known else math.nan,
        margin_min_per_weight=float(out.margin_min_per_weight[i]) if known else math.nan,
        min_edge=edge, min_edge_name=EDGES[edge].upper() if edge < 4 else "",
        time_to_tip=math.inf if known else math.nan,
        level=level, reason="" if level == 0 else ("stale imu" if not known else "margin"),
        reason_code=0 if level == 0 else (32 if not known else 1), reason_edge="", reason_value=math.nan,
        criterion="thesis_moment", convention=convention,
        support="+".join(w for w, m in zip(("rf", "rr", "lf", "lr"), out.support[i]) if m) if known else "",
        edge_names=names, edge_margin=np.array(out.edge_margin[i][present] if known else [], dtype=np.float64),
        edge_margin_per_weight=np.array(out.edge_margin_per_weight[i][present] if known else [], dtype=np.float64),
        margin_min_edge=EDGE_PAIR_NAMES[int(out.margin_min_edge[i])] if known and out.margin_min_edge[i] < 6 else "",
        tipping=bool(out.tipping[i]) if known else False, terrain_source="topic",
        sequence=i, session_id=0, auth_code=np.zeros(32, dtype=np.uint8))


def _numeric_msgs(store: Any, out: ModelOutput, i: int, stamp_ns: int, attitude: bool = True) -> dict[str, Any]:
    t = store.types
    header = _header(store, stamp_ns)
    att = np.asarray(out.attitude[i], dtype=np.float64) if attitude else np.full(3, np.nan)
    crit_nf = np.asarray(out.critical_normal_forces[i], dtype=np.float64)
    return {
        "/stability/normal_forces": t["rover_stability_msgs/msg/NormalForces"](
            header=header, normal_force=np.array(out.normal_force[i], dtype=np.float64),
            in_contact=np.array(out.in_contact[i], dtype=np.bool_),
            contact_case=int(out.contact_case[i]), contact_case_name="case"),
        "/stability/universal_moment": t["rover_stability_msgs/msg/UniversalMoment"](
            header=header, attitude=_vector(store, att), force=_vector(store, out.universal_force[i]),
            moment=_vector(store, out.universal_moment[i]),
            moment_gravity=_vector(store, out.moment_gravity[i]),
            moment_inertial=_vector(store, out.moment_inertial[i]),
            moment_normal=_vector(store, out.moment_normal[i]),
            moment_joint_torque=_vector(store, out.moment_joint_torque[i])),
        "/stability/critical_moments": t["rover_stability_msgs/msg/CriticalMoments"](
            header=header, front=float(out.critical_moments[i, 0]), rear=float(out.critical_moments[i, 1]),
            left=float(out.critical_moments[i, 2]), right=float(out.critical_moments[i, 3]),
            normal_forces_front=crit_nf[0].copy(), normal_forces_rear=crit_nf[1].copy(),
            normal_forces_left=crit_nf[2].copy(), normal_forces_right=crit_nf[3].copy(),
            edge_names=[n for n, p in zip(EDGE_PAIR_NAMES, ~np.isnan(out.edge_margin[i])) if p],
            edge_margin=np.array(out.edge_margin[i][~np.isnan(out.edge_margin[i])], dtype=np.float64),
            edge_margin_per_weight=np.array(out.edge_margin_per_weight[i][~np.isnan(out.edge_margin[i])],
                                            dtype=np.float64),
            margin_min=float(out.margin_min[i]), margin_min_edge="", level=0, reason=""),
    }


TYPES = {
    "/stability/margin": "rover_stability_msgs/msg/StabilityMargin",
    "/stability/normal_forces": "rover_stability_msgs/msg/NormalForces",
    "/stability/universal_moment": "rover_stability_msgs/msg/UniversalMoment",
    "/stability/critical_moments": "rover_stability_msgs/msg/CriticalMoments",
}


def _criteria_msg(store: Any, values: dict[str, np.ndarray], i: int, stamp_ns: int) -> Any:
    four = np.zeros(4)
    return store.types[CRITERIA_TYPE](
        header=_header(store, stamp_ns), force_angle=four, static_margin=four, energy_margin=four,
        dynamic_margin=four, force_angle_min=float(values["fasm_min"][i]),
        static_margin_min=float(values["ssm_min"][i]), energy_margin_min=float(values["nesm_min"][i]),
        dynamic_margin_min=float(values["dsm_min"][i]), time_to_tip=float(values["time_to_tip"][i]))


def write_output_bag(path: Path, t: np.ndarray, out: ModelOutput, levels: np.ndarray, convention: str,
                     drop: Optional[set[tuple[str, int]]] = None,
                     criteria: Optional[dict[str, np.ndarray]] = None, attitude: bool = True) -> Path:
    """An MCAP rosbag2 bag of the output topics as the node publishes them: one margin per row,
    the numeric topics only for rows that are not UNKNOWN. Messages are written topic by topic
    with the numeric topics in reverse order (log time = stamp), so a reader must join by header
    stamp. drop: (topic, row) pairs to leave out; criteria: optional column name -> (N,) values
    published as StabilityCriteria on /stability/criteria; attitude: UniversalMoment.attitude =
    the output's attitude (False: NaN, a producer that does not know it)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from rover_stability.bag.typestore import typestore

    store = typestore()
    drop = drop or set()
    stamps = [STAMP0_NS + int(round(float(x) * 1e9)) for x in t]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {topic: writer.add_connection(topic, typ, typestore=store) for topic, typ in TYPES.items()}
        for i, stamp in enumerate(stamps):
            msg = _margin_msg(store, out, i, int(levels[i]), stamp, convention)
            writer.write(conns["/stability/margin"], stamp, store.serialize_cdr(msg, TYPES["/stability/margin"]))
        for i in reversed(range(len(stamps))):
            if int(levels[i]) == UNKNOWN:
                continue
            for topic, msg in _numeric_msgs(store, out, i, stamps[i], attitude).items():
                if (topic, i) not in drop:
                    writer.write(conns[topic], stamps[i], store.serialize_cdr(msg, TYPES[topic]))
        if criteria is not None:
            conn = writer.add_connection("/stability/criteria", CRITERIA_TYPE, typestore=store)
            for i, stamp in enumerate(stamps):
                if int(levels[i]) != UNKNOWN:
                    msg = _criteria_msg(store, criteria, i, stamp)
                    writer.write(conn, stamp, store.serialize_cdr(msg, CRITERIA_TYPE))
    return path


# --- reading a CSV independently of results.read_csv ----------------------------------------------
def csv_rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="", encoding="utf-8") as stream:
        reader = csv.reader(stream)
        header = next(reader)
        return header, [dict(zip(header, row)) for row in reader]


def cell(row: dict[str, str], name: str) -> float:
    return float(row[name]) if row[name] != "" else math.nan


def level_names() -> set[str]:
    return set(LEVEL_NAMES.values())
