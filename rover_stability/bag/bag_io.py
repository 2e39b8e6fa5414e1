"""rosbag2 (MCAP) input bags: the thesis scenarios written as bags, and bags read back as
pipeline messages. rosbags 0.11 with :func:`rover_stability.bag.typestore.typestore` (ROS 2 Jazzy plus
rover_stability_msgs); no ROS graph involved.

Bag layout (every bag this module writes):

* rosbag2 version 9, MCAP storage, zstd chunk compression (rosbags' ``CompressionMode.STORAGE``:
  each MCAP chunk is zstd-compressed, as rosbag2's ``zstd_fast`` storage preset does, so
  ``metadata.yaml`` lists no bag-level compression and every MCAP reader decodes it);
* the offered QoS of each topic in the MCAP channel metadata and in ``metadata.yaml``
  (:func:`input_qos`: reliable, volatile, keep-last 100);
* log time = header stamp (ns), so a bag never carries wall time.

Input topics (:data:`INPUT_TOPICS`), kinds as in :mod:`rover_stability.pipeline.stability_pipeline`:

* ``/joint_states`` sensor_msgs/JointState, ``frame_id`` "": ``name`` = frames.JOINTS,
  ``position`` (rad), ``velocity`` (rad/s), ``effort`` empty;
* ``/imu/data`` sensor_msgs/Imu (REP 145), ``frame_id`` "base_link": the scenarios' IMU sits at
  the platform centre with the platform's axes (REP 103), so its frame IS base_link. Orientation
  (x, y, z, w) of base_link in a gravity-aligned world frame; angular velocity (rad/s) and
  specific force (m/s^2, gravity included: (0, 0, +g) at rest) in base_link. The readings are
  exact; the covariances are small nominal diagonal values (:data:`IMU_COVARIANCE`) so that no
  consumer reads them as "unknown" (all 0) or "not provided" (-1 in element 0);
* ``/terrain`` rover_stability_msgs/TerrainContact, ``frame_id`` "odom": ground height (m),
  longitudinal/lateral slope (rad) and contact hint per wheel RF, RR, LF, LR (physical).

Scenario clock: sample k of a scenario at rate R has t = k / R s and header stamp
``SCENARIO_EPOCH_NS + round(t * 1e9)`` (the epoch is 2023-11-14T22:13:20Z, so no stamp is 0).
Within one time step the messages are written imu, terrain, joint_states.

Header stamps are integer ns (pipeline/stamps.py) from the bag to the pipeline and back.
"""
from __future__ import annotations

import functools
import os
import secrets
import shutil
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np

from rover_stability.bag.typestore import typestore
from rover_stability.model import frames as fr
from rover_stability.pipeline.input_kernel import IMU_RAW_COLUMNS
from rover_stability.pipeline.input_stage import KIND_ORDER, MAP_KINDS, STEP_ORDER, MessageKind
from rover_stability.pipeline.map_stage import MapInputs
from rover_stability.pipeline.payloads import payload_of
from rover_stability.pipeline.stamps import split_ns, stamp_ns

if TYPE_CHECKING:
    from rosbags.interfaces import Qos
    from rosbags.typesys.store import Typestore

    from rover_stability.scenarios.thesis_scenarios import ScenarioSeries

#: t = 0 of every scenario bag: 2023-11-14T22:13:20Z (ns since the Unix epoch).
SCENARIO_EPOCH_NS: int = 1_700_000_000 * 1_000_000_000

#: pipeline kind -> (topic, message type).
INPUT_TOPICS: dict[str, tuple[str, str]] = {
    "imu": ("/imu/data", "sensor_msgs/msg/Imu"),
    "terrain": ("/terrain", "rover_stability_msgs/msg/TerrainContact"),
    "joint_states": ("/joint_states", "sensor_msgs/msg/JointState"),
}

#: The elevation-map inputs (terrain_source grid_map; pipeline kind -> (default topic, type)):
#: read by :func:`read_map_messages` when a bag has them.
MAP_TOPICS: dict[str, tuple[str, str]] = {
    "grid_map": ("/elevation_map", "grid_map_msgs/msg/GridMap"),
    "odometry": ("/odom", "nav_msgs/msg/Odometry"),
}

IMU_FRAME_ID = "base_link"
TERRAIN_FRAME_ID = "odom"
JOINT_STATES_FRAME_ID = ""

#: Diagonal covariances of the scenario IMU (row-major 3x3): orientation 1e-6 rad^2 (0.06 deg
#: standard deviation), angular velocity 1e-8 (rad/s)^2, linear acceleration 1e-6 (m/s^2)^2.
IMU_COVARIANCE: dict[str, float] = {
    "orientation": 1e-6, "angular_velocity": 1e-8, "linear_acceleration": 1e-6,
}



class BagError(RuntimeError):
    """A bag cannot be read or written as required; the message names the file and topic."""


def input_qos() -> Qos:
    """Offered QoS recorded for the input topics: reliable, volatile, keep-last 100."""
    from rover_stability.results.qos import INPUT_BAG_QOS, to_rosbags

    return to_rosbags(INPUT_BAG_QOS)


# --- writing ------------------------------------------------------------------------------------
def _header(store: Typestore, stamp_ns: int, frame_id: str) -> Any:
    sec, nanosec = split_ns(stamp_ns)
    Time = store.types["builtin_interfaces/msg/Time"]
    Header = store.types["std_msgs/msg/Header"]
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def _cov(value: float) -> np.ndarray:
    return np.diag([value] * 3).reshape(9).astype(np.float64)


def scenario_stamps_ns(t: np.ndarray) -> np.ndarray:
    """Header stamps (ns, int64) of scenario times t (s): SCENARIO_EPOCH_NS + round(t * 1e9)."""
    return SCENARIO_EPOCH_NS + np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


def scenario_messages(series: ScenarioSeries, store: Typestore | None = None
                      ) -> Iterator[tuple[str, int, Any]]:
    """(kind, stamp ns, rosbags message) for every sample of a scenario, per time step in the
    order imu, terrain, joint_states (see the module docstring for fields and frames)."""
    store = typestore() if store is None else store
    T = store.types
    Imu, Quaternion, Vector3 = (
        T["sensor_msgs/msg/Imu"],
        T["geometry_msgs/msg/Quaternion"],
        T["geometry_msgs/msg/Vector3"],
    )
    JointState, Terrain = T["sensor_msgs/msg/JointState"], T["rover_stability_msgs/msg/TerrainContact"]
    cov_o, cov_w, cov_a = (_cov(IMU_COVARIANCE[k]) for k in ("orientation", "angular_velocity", "linear_acceleration"))
    names = list(fr.JOINTS)

    def f64(a: Any) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=np.float64)

    for k, stamp in enumerate(scenario_stamps_ns(series.t)):
        stamp = int(stamp)
        q = series.imu_orientation[k]
        w = series.imu_angular_velocity[k]
        a = series.imu_linear_acceleration[k]
        yield (
            "imu",
            stamp,
            Imu(
                header=_header(store, stamp, IMU_FRAME_ID),
                orientation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
                orientation_covariance=cov_o.copy(),
                angular_velocity=Vector3(x=float(w[0]), y=float(w[1]), z=float(w[2])),
                angular_velocity_covariance=cov_w.copy(),
                linear_acceleration=Vector3(x=float(a[0]), y=float(a[1]), z=float(a[2])),
                linear_acceleration_covariance=cov_a.copy(),
            ),
        )
        yield (
            "terrain",
            stamp,
            Terrain(
                header=_header(store, stamp, TERRAIN_FRAME_ID),
                ground_height=f64(series.ground_height[k]),
                slope_longitudinal=f64(series.slope_longitudinal[k]),
                slope_lateral=f64(series.slope_lateral[k]),
                contact_hint=np.ascontiguousarray(series.contact_hint[k], dtype=np.uint8),
            ),
        )
        yield (
            "joint_states",
            stamp,
            JointState(
                header=_header(store, stamp, JOINT_STATES_FRAME_ID),
                name=names,
                position=f64(series.joint_position[k]),
                velocity=f64(series.joint_velocity[k]),
                effort=np.zeros(0, dtype=np.float64),
            ),
        )


def check_new_output(path: Path) -> None:
    """BagError if `path` exists: outputs are never overwritten."""
    if path.exists() or path.is_symlink():
        raise BagError(f"{path}: exists already; remove it or choose another output")


@dataclass
class StagedOutput:
    """An output (a directory) built under a temporary name next to its final place and
    renamed into place by :meth:`commit`, so that a half-written output never appears under the
    final name.

    ``staging`` (= ``<parent>/.<name>.partial-<random>``, a sibling of the final directory, so
    commit is one rename on one file system) does not exist yet: create it (``mkdir`` fails
    rather than reuse an existing directory), or let a writer create it. Use as a context manager:
    leaving it without commit (e.g. on an exception) removes the staging directory.

    No temporary parent: removing a directory costs ~4 ms on this machine's ext4 (the commit's
    rmdir of one was a quarter of ``evaluate --no-bag``'s time on a 600-cycle bag)."""

    final: Path
    replace: bool = False
    staging: Path = field(init=False)
    _committed: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        self.final = Path(self.final)
        if not self.replace:
            check_new_output(self.final)
        parent = self.final.parent
        parent.mkdir(parents=True, exist_ok=True)
        self.staging = parent / f".{self.final.name}.partial-{os.getpid()}-{secrets.token_hex(8)}"

    def commit(self) -> Path:
        """Rename the staging directory to the final name (atomic on one file system); with
        replace=True an existing final directory is swapped out and removed."""
        old = None
        if self.final.exists():
            if not self.replace:
                raise BagError(f"{self.final}: exists already; remove it or choose another output")
            old = self.staging.with_name(f"{self.staging.name}.old")
            os.rename(self.final, old)
        try:
            os.rename(self.staging, self.final)
        except OSError:
            if old is not None:               # the old output back under its name
                os.rename(old, self.final)
            raise
        self._committed = True
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return self.final

    def discard(self) -> None:
        """Remove the staging directory (nothing once committed)."""
        if not self._committed:
            shutil.rmtree(self.staging, ignore_errors=True)

    def __enter__(self) -> StagedOutput:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.discard()


def open_writer(path: Path, compress: bool = True) -> Any:
    """A rosbags Writer (version 9, MCAP, zstd chunks when `compress`) for a NEW directory."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compress:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    return writer


def write_bag(
    path: Path,
    topics: Sequence[tuple[str, str, str, Sequence[Qos]]],
    messages: Iterable[tuple[str, int, Any]],
    store: Typestore | None = None,
    custom_data: dict[str, str] | None = None,
) -> dict[str, int]:
    """Write a bag at the new directory `path` (in place: stage it with StagedOutput).

    topics: (key, topic, msgtype, offered QoS profiles), key an arbitrary label; messages:
    (key, stamp ns, rosbags message), the stamp is also the log time. Returns the message count
    per key."""
    store = typestore() if store is None else store
    counts = {key: 0 for key, *_ in topics}
    with open_writer(path) as writer:
        connections = {
            key: (writer.add_connection(topic, msgtype, typestore=store, offered_qos_profiles=list(qos)), msgtype)
            for key, topic, msgtype, qos in topics
        }
        for key, value in (custom_data or {}).items():
            writer.set_custom_data(key, value)
        for key, stamp, msg in messages:
            connection, msgtype = connections[key]
            writer.write(connection, int(stamp), store.serialize_cdr(msg, msgtype))
            counts[key] += 1
    return counts


def write_scenario_bag(series: ScenarioSeries, path: Path, rate_hz: float) -> dict[str, int]:
    """The scenario as an input bag in the NEW directory `path` (written in place; the caller
    stages it). Returns the message count per kind."""
    spec = series.spec
    custom = {
        "rover_stability.scenario": spec.name,
        "rover_stability.rate_hz": f"{rate_hz:g}",
        "rover_stability.epoch_ns": str(SCENARIO_EPOCH_NS),
    }
    qos = [input_qos()]
    topics = [(kind, *INPUT_TOPICS[kind], qos) for kind in STEP_ORDER]
    return write_bag(Path(path), topics, scenario_messages(series), custom_data=custom)


# --- reading ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BagMessage:
    """One input message: kind (pipeline kind), header stamp (ns), message type, the decoded
    rosbags message, its serialized CDR bytes (as stored in the bag) and its log time (ns)."""

    kind: str
    stamp_ns: int
    msgtype: str
    msg: Any
    data: bytes
    log_time_ns: int


@dataclass
class InputBag:
    """The input messages of a bag.

    path: the bag directory; where: the bag and its file(s), for messages; topics: kind ->
    topic; messages: in arrival order (:data:`ARRIVAL_KINDS`: by log time, imu and terrain before
    joint_states at equal log times; InputArrays.pipeline_messages' order), which is stamp order
    in a bag this module writes (log time = header stamp); counts: per kind."""

    path: Path
    where: str
    topics: dict[str, str]
    messages: list[BagMessage]
    counts: dict[str, int]

    @property
    def first_stamp_ns(self) -> int:
        return min(m.stamp_ns for m in self.messages)

    def pipeline_messages(self) -> list[tuple[str, int, dict[str, Any]]]:
        """(kind, stamp ns, payload) for StabilityPipeline.run_messages, same order."""
        return [(m.kind, m.stamp_ns, payload_of(m.kind, m.msg)) for m in self.messages]

    def joint_stamps_ns(self) -> list[int]:
        """Header stamps (ns) of the joint states, in order: one pipeline cycle each."""
        return [m.stamp_ns for m in self.messages if m.kind == "joint_states"]

    def steps(self) -> list[list[BagMessage]]:
        """The messages grouped into time steps, each ending with its joint state (and holding
        the imu/terrain messages since the previous one); messages after the last joint state
        form a final step without one."""
        out: list[list[BagMessage]] = []
        current: list[BagMessage] = []
        for m in self.messages:
            current.append(m)
            if m.kind == "joint_states":
                out.append(current)
                current = []
        if current:
            out.append(current)
        return out


def bag_directory(path: Path) -> Path:
    """The rosbag2 directory of `path` (a bag directory, or the .mcap file inside one)."""
    p = Path(path)
    if p.is_file() and p.suffix == ".mcap":
        p = p.parent
    if not p.exists():
        raise BagError(f"{path}: no such bag")
    if not p.is_dir():
        raise BagError(f"{path}: not a rosbag2 bag directory (nor an .mcap file in one)")
    if not (p / "metadata.yaml").is_file():
        raise BagError(f"{p}: not a rosbag2 bag (no metadata.yaml)")
    return p


def _files_of(bag: Path) -> str:
    return ", ".join(sorted(p.name for p in bag.glob("*.mcap"))) or "no .mcap file"


def open_reader(path: Path) -> Any:
    """An open rosbags rosbag2 Reader of the bag at `path`; BagError naming the file when the
    bag cannot be opened (missing or bad metadata.yaml, truncated or corrupted MCAP)."""
    from rosbags.rosbag2 import Reader

    bag = bag_directory(path)
    try:
        reader = Reader(bag)
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError, but also struct/OS errors on bad files
        raise BagError(f"{bag} ({_files_of(bag)}): cannot open the bag: {exc}") from None
    return reader


def _check_connection(where: str, topic: str, conn: Any, expected: str, store: Typestore) -> None:
    if conn.msgtype not in store.types:
        raise BagError(f"{where}: topic {topic} has the unknown message type {conn.msgtype} (expected {expected})")
    if conn.msgtype != expected:
        raise BagError(f"{where}: topic {topic} has type {conn.msgtype}, expected {expected}")
    digest = getattr(conn, "digest", "") or ""
    if digest.startswith("RIHS01_") and digest != _type_hash(store, conn.msgtype):
        raise BagError(
            f"{where}: topic {topic} records {conn.msgtype} with type hash {digest}, which "
            f"differs from this package's definition ({_type_hash(store, conn.msgtype)})"
        )


#: (id of a typestore, msgtype) -> (that store, its RIHS01 hash of msgtype): rosbags computes the
#: hash from the type's definition on every call (~0.1 ms), evaluate checks every input topic.
_TYPE_HASHES: dict[tuple[int, str], tuple[Typestore, str]] = {}


def _type_hash(store: Typestore, msgtype: str) -> str:
    """store.hash_rihs01(msgtype), remembered per store (a type's definition in a store does not
    change: rosbags refuses to register a different one under the same name)."""
    hit = _TYPE_HASHES.get((id(store), msgtype))
    if hit is None or hit[0] is not store:
        hit = (store, store.hash_rihs01(msgtype))
        _TYPE_HASHES[(id(store), msgtype)] = hit
    return hit[1]


def _selected_connections(path: Path, topics: dict[str, str] | None, store: Typestore,
                          required: Sequence[str]) -> tuple[Path, str, dict[str, str], Any, list[Any]]:
    """Open the bag and check its input connections: (bag directory, where, kind -> topic, the
    open reader, the selected connections). BagError naming the file and topic (see
    :func:`read_inputs`); the reader is closed on error."""
    bag = bag_directory(path)
    wanted = {kind: (topics or {}).get(kind, INPUT_TOPICS[kind][0]) for kind in STEP_ORDER}
    where = f"{bag} ({_files_of(bag)})"
    reader = open_reader(bag)
    try:
        by_topic: dict[str, list[Any]] = {}
        for conn in reader.connections:
            by_topic.setdefault(conn.topic, []).append(conn)
        selected = []
        for kind in STEP_ORDER:
            topic = wanted[kind]
            conns = by_topic.get(topic, [])
            if not conns and kind in required:
                present = ", ".join(sorted(by_topic)) or "none"
                raise BagError(f"{where}: no topic {topic} ({INPUT_TOPICS[kind][1]}) in the bag "
                               f"(its topics: {present})")
            for conn in conns:
                _check_connection(where, topic, conn, INPUT_TOPICS[kind][1], store)
                selected.append(conn)
    except BaseException:
        reader.close()
        raise
    return bag, where, wanted, reader, selected


def _reading_failed(where: str, wanted: dict[str, str], n: int, topic: str, exc: BaseException) -> BagError:
    last = f", the last one on {topic}" if topic else ""
    return BagError(f"{where}: reading the messages of {', '.join(wanted.values())} failed after "
                    f"{n} messages{last} (truncated or corrupted file?): {type(exc).__name__}: {exc}")


def read_inputs(path: Path, *, topics: dict[str, str] | None = None, store: Typestore | None = None,
                required: Sequence[str] = STEP_ORDER) -> InputBag:
    """Read the input topics of a bag (see :class:`InputBag`).

    topics: kind -> topic (default :data:`INPUT_TOPICS`). Every kind in `required` must be in
    the bag with its message type (known to the typestore, with the same RIHS01 hash when the
    bag records one) and at least one message. Other topics are ignored. Raises BagError naming
    the file and the topic."""
    store = typestore() if store is None else store
    bag, where, wanted, reader, selected = _selected_connections(path, topics, store, required)
    kind_of_topic = {topic: kind for kind, topic in wanted.items()}
    try:
        out: list[BagMessage] = []
        counts = {kind: 0 for kind in STEP_ORDER}
        topic = ""
        try:
            for conn, logtime, data in reader.messages(connections=selected):
                topic = conn.topic
                kind = kind_of_topic[topic]
                try:
                    msg: Any = store.deserialize_cdr(data, conn.msgtype)
                except Exception as exc:
                    raise BagError(f"{where}: topic {topic}: message {counts[kind]} cannot be decoded "
                                   f"as {conn.msgtype}: {exc}") from None
                ns = stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)
                out.append(BagMessage(kind, ns, conn.msgtype, msg, bytes(data), int(logtime)))
                counts[kind] += 1
        except BagError:
            raise
        except Exception as exc:
            raise _reading_failed(where, wanted, len(out), topic, exc) from None
    finally:
        reader.close()
    for kind in required:
        if counts[kind] == 0:
            raise BagError(f"{where}: topic {wanted[kind]} has no messages")
    out.sort(key=lambda m: (m.log_time_ns, KIND_ORDER[m.kind], ARRIVAL_KINDS.index(m.kind)))  # stable
    return InputBag(path=bag, where=where, topics=wanted, messages=out, counts=counts)


def read_map_messages(path: Path, *, topics: dict[str, str] | None = None,
                      store: Typestore | None = None) -> MapInputs:
    """The grid map and odometry messages of a bag (:data:`MAP_TOPICS`; topics: kind -> topic to
    use instead) as pipeline messages (kind, header stamp ns, payload) in arrival order (log time;
    stable: equal log times keep the reader's order), with their log times; empty when the bag
    has neither topic. Raises BagError naming the file and topic."""
    store = typestore() if store is None else store
    bag = bag_directory(path)
    where = f"{bag} ({_files_of(bag)})"
    wanted = {kind: (topics or {}).get(kind, MAP_TOPICS[kind][0]) for kind in MAP_TOPICS}
    kind_of_topic = {topic: kind for kind, topic in wanted.items()}
    out: list[tuple[str, int, dict[str, Any]]] = []
    log: list[int] = []
    listed = _listed_topics(bag)
    if listed is not None and not listed & set(kind_of_topic):
        return MapInputs()         # no map topic (rosbags' Reader would take ~0.1 s to say so)
    reader = open_reader(bag)
    try:
        selected = [c for c in reader.connections if c.topic in kind_of_topic]
        for conn in selected:
            _check_connection(where, conn.topic, conn, MAP_TOPICS[kind_of_topic[conn.topic]][1], store)
        if not selected:
            return MapInputs()
        topic = ""
        try:
            for conn, logtime, data in reader.messages(connections=selected):
                topic = conn.topic
                msg: Any = store.deserialize_cdr(data, conn.msgtype)
                kind = kind_of_topic[topic]
                out.append((kind, stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec), payload_of(kind, msg)))
                log.append(int(logtime))
        except Exception as exc:
            raise _reading_failed(where, wanted, len(out), topic, exc) from None
    finally:
        reader.close()
    order = np.argsort(np.array(log, dtype=np.int64), kind="stable")
    return MapInputs([out[i] for i in order.tolist()], np.array(log, dtype=np.int64)[order])


def column_payloads(kind: str, a: Any) -> list[dict[str, Any]]:
    """The pipeline payloads (as :func:`payload_of`) of the rows of a
    :class:`fast_decode.DecodedTopic` of `kind`, in order (InputArrays.payloads, and the node's
    raw subscriptions through fast_decode.StreamDecoder). Array fields are views of the columns
    (float64 as decoded; the input stage copies what it keeps), the IMU's vectors lists of floats."""
    c = a.columns
    n = len(a)
    if kind == "joint_states":
        pos, vel = np.asarray(c["position"], dtype=float), np.asarray(c["velocity"], dtype=float)
        npos, nvel = a.counts["position"].tolist(), a.counts["velocity"].tolist()
        names = c["name"]
        return [{"names": list(names[i]), "position": pos[i, :npos[i]], "velocity": vel[i, :nvel[i]]}
                for i in range(n)]
    if kind == "imu":
        qx, qy, qz, qw = (c[f"orientation.{k}"].tolist() for k in "xyzw")
        wx, wy, wz = (c[f"angular_velocity.{k}"].tolist() for k in "xyz")
        fx, fy, fz = (c[f"linear_acceleration.{k}"].tolist() for k in "xyz")
        cov0 = c["orientation_covariance"][:, 0].tolist()
        return [{"orientation_xyzw": [qx[i], qy[i], qz[i], qw[i]], "orientation_covariance0": cov0[i],
                 "angular_velocity_body": [wx[i], wy[i], wz[i]], "linear_acceleration_body": [fx[i], fy[i], fz[i]]}
                for i in range(n)]
    if kind == "terrain":
        gh, sl, sla = (np.asarray(c[name], dtype=float) for name in ("ground_height", "slope_longitudinal",
                                                                    "slope_lateral"))
        hint = np.asarray(c["contact_hint"], dtype=np.uint8)
        return [{"ground_height": gh[i], "slope_longitudinal": sl[i], "slope_lateral": sla[i], "contact_hint": hint[i]}
                for i in range(n)]
    raise ValueError(f"unknown message kind {kind!r}")


#: The decoded Imu columns of input_kernel.imu_rows' raw row, in its order (input_stage.imu_row's):
#: the orientation (x, y, z, w), the angular velocity and the linear acceleration (x, y, z, body
#: frame); orientation_covariance[0] follows.
_IMU_RAW_COLUMNS = (tuple(f"orientation.{k}" for k in "xyzw") + tuple(f"angular_velocity.{k}" for k in "xyz")
                    + tuple(f"linear_acceleration.{k}" for k in "xyz"))


def imu_raw_rows(a: Any) -> np.ndarray:
    """The raw rows (n, input_kernel.IMU_RAW_COLUMNS) float64 of a :class:`fast_decode.DecodedTopic`
    of sensor_msgs/Imu: what input_stage.imu_row writes from :func:`column_payloads`' payload of
    each row (the same values), for InputStage.on_imu_raw (the node's IMU without a payload)."""
    c = a.columns
    if len(a) == 1:                 # the node's one message: its values in one list (no Python list per field)
        return np.array([[c[name][0] for name in _IMU_RAW_COLUMNS] + [c["orientation_covariance"][0, 0]]],
                        dtype=np.float64)
    rows = np.empty((len(a), IMU_RAW_COLUMNS))
    for k, name in enumerate(_IMU_RAW_COLUMNS):
        rows[:, k] = c[name]
    rows[:, IMU_RAW_COLUMNS - 1] = c["orientation_covariance"][:, 0]
    return rows


def terrain_rows_of(a: Any) -> np.ndarray:
    """The rows (n, 4, 4) float64 of a :class:`fast_decode.DecodedTopic` of TerrainContact
    (ground_height, slope_longitudinal, slope_lateral, contact_hint; physical wheel order): what
    input_stage.terrain_row writes from :func:`column_payloads`' payload of each row (the same
    values), for InputStage.on_terrain_rows (the node's terrain without a payload)."""
    c = a.columns
    fields = (c["ground_height"], c["slope_longitudinal"], c["slope_lateral"], c["contact_hint"])
    if len(a) == 1:                 # the node's one message: its four (1, 4) rows in one concatenation
        return np.concatenate(fields, dtype=np.float64).reshape(1, 4, 4)
    return np.stack(fields, axis=1, dtype=np.float64)


# --- reading into arrays -----------------------------------------------------------------------
@dataclass
class InputArrays:
    """The input messages of a bag as columns (:class:`fast_decode.DecodedTopic`), per kind.

    Each kind's rows are in arrival order: by log time (stable: equal log times keep the reader's
    order), the order a node subscribed to the recording receives them (:data:`ARRIVAL_KINDS`).
    path, where, topics, counts as in InputBag; arrays: kind -> DecodedTopic (kinds absent from
    the bag are missing); stamp_ns: kind -> (n,) int64 header stamps; fallback: messages rosbags
    decoded because no column layout fitted them (0 for a regular bag)."""

    path: Path
    where: str
    topics: dict[str, str]
    counts: dict[str, int]
    arrays: dict[str, Any]
    stamp_ns: dict[str, np.ndarray]

    @property
    def fallback(self) -> int:
        return sum(int(a.fallback) for a in self.arrays.values())

    @property
    def first_stamp_ns(self) -> int:
        return int(min(int(s.min()) for s in self.stamp_ns.values() if s.size))

    def joint_stamps_ns(self) -> list[int]:
        """Header stamps (ns) of the joint states, in order: one pipeline cycle each."""
        return self.stamp_ns["joint_states"].tolist() if "joint_states" in self.stamp_ns else []

    def payloads(self, kind: str) -> list[dict[str, Any]]:
        """The pipeline payloads (as :func:`payload_of`) of a kind's rows, in order."""
        a = self.arrays.get(kind)
        return [] if a is None else column_payloads(kind, a)

    def held_by_stamp_sync(self, config: Any, timeout: float, maps: MapInputs | None = None) -> InputArrays:
        """These inputs with each joint state's log time moved to when a node under
        ``sync_policy: stamp`` (sync_timeout `timeout` s) runs it (stamp_sync.release_log_times:
        once every input it waits for, InputStage.required_kinds, has a message stamped at or
        after it): evaluate's arrival order then is that node's order of work, on a recording whose
        inputs came late as on one logged in stamp order. config: the PipelineConfig; maps: the
        recording's map messages. A recording that jumps back in time is left as it is (the node's
        newest stamps restart at a jump)."""
        from rover_stability.pipeline.config import TerrainSource
        from rover_stability.pipeline.stamp_sync import release_log_times
        from rover_stability.pipeline.terrain_source import topic_required

        js = self.arrays.get("joint_states")
        if js is None or not len(js) or any(t.size and int(t.max()) > 0
                                            for t in self.timelines(config.time_jump_tolerance).values()):
            return self
        always = int(np.iinfo(np.int64).min)

        def stream(kind: str) -> tuple[np.ndarray, np.ndarray]:
            if kind in MAP_KINDS:
                m = maps if maps is not None else MapInputs()
                rows = [i for i, msg in enumerate(m.messages) if msg[0] == kind]
                return (np.array([int(m.messages[i][1]) for i in rows], dtype=np.int64),
                        np.asarray(m.log_ns, dtype=np.int64)[rows])
            if kind not in self.arrays:
                return np.zeros(0, np.int64), np.zeros(0, np.int64)
            return (np.asarray(self.stamp_ns[kind], dtype=np.int64),
                    np.asarray(self.arrays[kind].log_time_ns, dtype=np.int64))

        def first_log(kind: str) -> int:
            logs = stream(kind)[1]
            return int(logs[0]) if logs.size else int(np.iinfo(np.int64).max)

        waits: list[tuple[np.ndarray, np.ndarray, int]] = []
        if config.imu_required:
            waits.append((*stream(MessageKind.IMU), always))
        if topic_required(config.terrain_source, config.support_plane_possible, False):
            waits.append((*stream(MessageKind.TERRAIN), always))
        elif topic_required(config.terrain_source, config.support_plane_possible, True):
            waits.append((*stream(MessageKind.TERRAIN), first_log(MessageKind.TERRAIN)))
        if config.terrain_source in (TerrainSource.GRID_MAP, TerrainSource.AUTO):
            since = always if config.terrain_source == TerrainSource.GRID_MAP else first_log(MessageKind.GRID_MAP)
            waits.extend((*stream(kind), since) for kind in MAP_KINDS)
        held = release_log_times(self.stamp_ns["joint_states"], js.log_time_ns, waits, timeout)
        return replace(self, arrays={**self.arrays, "joint_states": replace(js, log_time_ns=held)})

    def _arrival(self, maps: MapInputs | None = None) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
        """Every message of the recording (the inputs, and `maps`) in arrival order
        (:data:`ARRIVAL_KINDS`): (kinds present, in ARRIVAL_KINDS order; which (m,) index into
        them; row (m,) the row of its kind; order (m,) the arrival order of the concatenation)."""
        kinds = [kind for kind in ARRIVAL_KINDS if kind in self.arrays or (maps and kind == _MAPS)]
        logs, ranks = [], []
        for kind in kinds:
            log = np.asarray(maps.log_ns if kind == _MAPS and maps else self.arrays[kind].log_time_ns, dtype=np.int64)
            logs.append(log)
            ranks.append(np.full(log.shape[0], KIND_ORDER[MAP_KINDS[0]] if kind == _MAPS else KIND_ORDER[kind]))
        sizes = [x.shape[0] for x in logs]
        which = np.concatenate([np.full(k, j) for j, k in enumerate(sizes)]) if sizes else np.zeros(0, np.intp)
        row = np.concatenate([np.arange(k) for k in sizes]) if sizes else np.zeros(0, np.intp)
        log = np.concatenate(logs) if logs else np.zeros(0, np.int64)
        rank = np.concatenate(ranks) if ranks else np.zeros(0, np.int64)
        order = np.lexsort((rank, log))           # by log time, then kind rank; stable (kinds' order)
        return kinds, which, row, order

    def timelines(self, tolerance: float) -> dict[str, np.ndarray]:
        """kind -> (n,) the timeline of each row (0, then 1 after the first jump back in time,
        ...: pipeline/time_jump.py applied in arrival order, :data:`ARRIVAL_KINDS`)."""
        from rover_stability.pipeline.stamps import ns_from_seconds
        from rover_stability.pipeline.time_jump import timelines

        out = {kind: np.zeros(len(self.arrays[kind]), dtype=np.int64) for kind in self.arrays}
        kinds, which, row, order = self._arrival()
        if not kinds:
            return out
        stamp = np.concatenate([np.asarray(self.stamp_ns[k], dtype=np.int64) for k in kinds])
        s = stamp[order]
        # no stamp more than the tolerance behind the newest before it: no jump (the detector's
        # newest stamp is then the running maximum), every message on timeline 0
        if not np.any(s < np.maximum.accumulate(s) - ns_from_seconds(tolerance)):
            return out
        line = timelines([kinds[j] for j in which[order].tolist()], s, tolerance)
        for j, kind in enumerate(kinds):
            mine = which[order] == j
            out[kind][row[order][mine]] = line[mine]
        return out

    def map_timelines(self, timelines: dict[str, np.ndarray], maps: MapInputs) -> np.ndarray:
        """(m,) the timeline of each map message (`timelines`: :meth:`timelines`): the one current
        when it arrives (:data:`ARRIVAL_KINDS`; a map message never jumps itself: the node checks
        the joint states, IMU and terrain for jumps, and drops its maps at one)."""
        kinds, which, row, order = self._arrival(maps)
        out = np.zeros(len(maps), dtype=np.int64)
        line = 0
        for j, r in zip(which[order].tolist(), row[order].tolist()):
            if kinds[j] == _MAPS:
                out[r] = line
            else:
                line = int(timelines[kinds[j]][r])
        return out

    def pipeline_messages(self, maps: MapInputs | None = None) -> list[tuple[str, int, dict[str, Any]]]:
        """(kind, stamp ns, payload) for StabilityPipeline.run_messages: every input message and
        the map messages `maps` in arrival order (:data:`ARRIVAL_KINDS`), the order a node
        subscribed to the recording receives them."""
        kinds, which, row, order = self._arrival(maps)
        listed: list[list[tuple[str, int, Any]]] = []
        for kind in kinds:
            if kind == _MAPS:
                assert maps is not None
                listed.append([(str(k), int(ns), p) for k, ns, p in maps.messages])
            else:
                ns = self.stamp_ns[kind].tolist()
                listed.append([(kind, ns[i], payload) for i, payload in enumerate(self.payloads(kind))])
        return [listed[j][r] for j, r in zip(which[order].tolist(), row[order].tolist())]


_MAPS = "maps"
#: The arrival order of a recording's messages, the order a node subscribed to it receives them
#: (evaluate's per-cycle pipeline and its batch, and the jumps back in time, follow it): by log
#: time; at equal log times imu, terrain and the map messages before joint_states (KIND_ORDER),
#: then in this order of the kinds (the map messages, grid map and odometry, one list: _MAPS),
#: then a kind's own order (the reader's).
ARRIVAL_KINDS: tuple[str, ...] = (*STEP_ORDER[:-1], _MAPS, STEP_ORDER[-1])


def _metadata(bag: Path) -> Any:
    """metadata.yaml's rosbag2_bagfile_information, read with PyYAML's C loader (~100x faster
    than rosbags' ruamel; parsed once per file version: evaluate asks for the inputs and then
    the maps); KeyError, OSError or yaml.YAMLError when it is not there or unusual."""
    path = bag / "metadata.yaml"
    st = path.stat()
    return _parsed_metadata(str(path), st.st_mtime_ns, st.st_size)["rosbag2_bagfile_information"]


@functools.lru_cache(maxsize=8)
def _parsed_metadata(path: str, _mtime_ns: int, _size: int) -> Any:
    import yaml

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    return yaml.load(Path(path).read_text(encoding="utf-8"), Loader=loader)


def _listed_topics(bag: Path) -> set[str] | None:
    """The topics metadata.yaml lists, or None when it cannot say (rosbags then opens the bag)."""
    import yaml

    try:
        return {str(entry["topic_metadata"]["name"]) for entry in _metadata(bag)["topics_with_message_count"]}
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return None


def _plain_mcap_bag(path: Path, topics: dict[str, str] | None, store: Typestore,
                    required: Sequence[str]) -> tuple[Path, str, dict[str, str], list[Path], dict[str, str]] | None:
    """The fast path's view of a regular bag: (bag, where, kind -> topic, .mcap files, topic ->
    msgtype) from metadata.yaml (read with PyYAML's C loader, ~100x faster than rosbags'
    ruamel), or None when anything is unusual (then rosbags opens the bag and reports)."""
    import yaml

    try:
        bag = bag_directory(path)
        info = _metadata(bag)
        if int(info["version"]) > 9 or info["storage_identifier"] != "mcap" or info.get("compression_mode"):
            return None
        files = [bag / Path(str(x)).name for x in info["relative_file_paths"]]
        if not files or any(f.suffix != ".mcap" or not f.is_file() for f in files):
            return None
        wanted = {kind: (topics or {}).get(kind, INPUT_TOPICS[kind][0]) for kind in STEP_ORDER}
        by_topic: dict[str, list[Any]] = {}
        for entry in info["topics_with_message_count"]:
            meta = entry["topic_metadata"]
            if meta.get("serialization_format", "cdr") != "cdr":
                return None
            conn = SimpleNamespace(topic=meta["name"], msgtype=meta["type"],
                                   digest=str(meta.get("type_description_hash") or ""))
            by_topic.setdefault(conn.topic, []).append(conn)
        where = f"{bag} ({_files_of(bag)})"
        topic_types: dict[str, str] = {}
        for kind in STEP_ORDER:
            conns = by_topic.get(wanted[kind], [])
            if not conns and kind in required:
                return None
            for conn in conns:
                _check_connection(where, wanted[kind], conn, INPUT_TOPICS[kind][1], store)
                topic_types[conn.topic] = conn.msgtype
    except (BagError, OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        return None
    return bag, where, wanted, files, topic_types


def read_input_arrays(path: Path, *, topics: dict[str, str] | None = None, store: Typestore | None = None,
                      required: Sequence[str] = STEP_ORDER) -> InputArrays:
    """Read the input topics of a bag into arrays (see :class:`InputArrays`), with the checks
    and errors of :func:`read_inputs`.

    Fast path (a regular MCAP bag, no file compression): metadata.yaml and the connections are
    checked as read_inputs checks them, the payloads decoded column-wise by
    :mod:`rover_stability.bag.fast_decode`. Anything else, or anything the fast path cannot
    parse, goes through rosbags' Reader (which reports bad bags naming the file and topic);
    its payloads are decoded column-wise too."""
    from rover_stability.bag import fast_decode as fd

    store = typestore() if store is None else store
    parts: dict[str, list[Any]] | None = None
    plain = _plain_mcap_bag(path, topics, store, required)
    if plain is not None:
        bag, where, wanted, files, topic_types = plain
        try:
            parts = {}
            for file in files:
                for topic, decoded in fd.decode_file(file, topic_types, store).items():
                    parts.setdefault(topic, []).append(decoded)
        except Exception:  # noqa: BLE001 - anything unusual: rosbags reads it and reports
            parts = None
    if parts is None:
        bag, where, wanted, reader, selected = _selected_connections(path, topics, store, required)
        topic_types = {conn.topic: conn.msgtype for conn in selected}
        try:
            parts = _raw_from_rosbags(reader, selected, where, wanted, topic_types, store)
        finally:
            reader.close()
    kind_of_topic = {topic: kind for kind, topic in wanted.items()}
    arrays: dict[str, Any] = {}
    stamps: dict[str, np.ndarray] = {}
    counts = {kind: 0 for kind in STEP_ORDER}
    for topic, pieces in parts.items():
        kind = kind_of_topic[topic]
        decoded = fd.concatenate(pieces)
        log = decoded.log_time_ns
        if log.size > 1 and bool(np.any(log[1:] < log[:-1])):
            decoded = decoded.take(np.argsort(log, kind="stable"))
        arrays[kind] = decoded                   # (already in arrival order: no copy)
        stamps[kind] = decoded.stamp_ns
        counts[kind] = len(decoded)
    for kind in required:
        if counts[kind] == 0:
            raise BagError(f"{where}: topic {wanted[kind]} has no messages")
    return InputArrays(path=bag, where=where, topics=wanted, counts=counts, arrays=arrays, stamp_ns=stamps)


def _raw_from_rosbags(reader: Any, selected: list[Any], where: str, wanted: dict[str, str],
                      topic_types: dict[str, str], store: Typestore) -> dict[str, list[Any]]:
    """topic -> [DecodedTopic] with rosbags' reader supplying the payloads (BagError as in
    read_inputs on a truncated or corrupted file)."""
    from rover_stability.bag import fast_decode as fd

    rows: dict[str, list[tuple[int, bytes]]] = {}
    topic, n = "", 0
    try:
        for conn, logtime, data in reader.messages(connections=selected):
            topic = conn.topic
            rows.setdefault(topic, []).append((int(logtime), bytes(data)))
            n += 1
    except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds on a bad file
        raise _reading_failed(where, wanted, n, topic, exc) from None
    out: dict[str, list[Any]] = {}
    for topic, items in rows.items():
        lengths = np.array([len(d) for _, d in items], dtype=np.int64)
        start = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        raw = fd.RawChannel(topic, np.frombuffer(b"".join(d for _, d in items), dtype=np.uint8),
                            np.array([t for t, _ in items], dtype=np.int64), start, lengths)
        try:
            out[topic] = [fd.decode_topic(raw, topic_types[topic], store)]
        except Exception as exc:  # noqa: BLE001 - rosbags' decode errors vary
            raise BagError(f"{where}: topic {topic}: cannot be decoded as {topic_types[topic]}: {exc}") from None
    return out
