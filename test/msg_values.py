"""Generic message values for tests: fill any ROS 2 message type with non-trivial values and
convert them to/from rclpy, rosbags and mcap-ros2 objects.

A *tree* is the plain-Python form of a message: a dict field -> value, nested messages as dicts,
arrays as lists of Python scalars. Field definitions come from a rosbags typestore
(``rover_stability.bag.typestore.typestore()``), so the same code serves every message of the package
and of the standard Jazzy set.

Used by test_messages.py and by the child publisher _publish_messages.py; other tests may reuse
it (``import msg_values``; pytest puts test/ on sys.path).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
from rosbags.interfaces import Nodetype

Tree = dict[str, Any]

#: numpy dtypes of ROS primitive types (rosbags wants arrays of exactly these).
DTYPES: dict[str, type[np.generic]] = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}
_INT_BITS: dict[str, tuple[bool, int]] = {
    "byte": (False, 8), "char": (False, 8),
    "int8": (True, 8), "uint8": (False, 8), "int16": (True, 16), "uint16": (False, 16),
    "int32": (True, 32), "uint32": (False, 32), "int64": (True, 64), "uint64": (False, 64),
}


def fields(store: Any, typename: str) -> list[tuple[str, tuple[Any, Any]]]:
    """``[(field name, (Nodetype, detail)), ...]`` of a type in a rosbags typestore."""
    return list(store.fielddefs[typename][1])


def constants(store: Any, typename: str) -> dict[str, Any]:
    """The type's constants ``{NAME: value}``."""
    return {name: value for name, _kind, value in store.fielddefs[typename][0]}


class _Counter:
    def __init__(self, seed: int) -> None:
        self.k = seed * 1009

    def __next__(self) -> int:
        self.k += 1
        return self.k


def _base_value(base: str, k: int, name: str) -> Any:
    if base in ("float32", "float64"):
        # Exactly representable values (multiples of 1/8, both signs) and non-finite ones:
        # the monitor publishes NaN (unknown) and +Inf (no predicted tip) by contract.
        special = k % 11
        if special == 5:
            return math.nan
        if special == 9:
            return -math.inf if k % 2 else math.inf
        return ((k * 37) % 4001 - 2000) / 8.0
    if base == "bool":
        return k % 3 != 0
    if base == "string":
        return f"{name}-{k}-Grad°µ"  # non-ASCII on purpose (UTF-8 on the wire)
    if base in _INT_BITS:
        signed, bits = _INT_BITS[base]
        if name == "nanosec":
            return (k * 7919) % 1_000_000_000
        span = 1 << min(bits, 31)
        value = (k * 2654435761) % span
        return value - span // 2 if signed else value
    raise NotImplementedError(f"primitive type {base!r}")


def sample_tree(store: Any, typename: str, seed: int = 0) -> Tree:
    """Deterministic non-trivial values for every field of ``typename`` (nested included)."""
    return _fill(store, typename, _Counter(seed))


def _fill(store: Any, typename: str, counter: _Counter) -> Tree:
    tree: Tree = {}
    for name, (kind, detail) in fields(store, typename):
        tree[name] = _fill_node(store, name, kind, detail, counter)
    return tree


def _fill_node(store: Any, name: str, kind: Any, detail: Any, counter: _Counter) -> Any:
    if kind == Nodetype.BASE:
        return _base_value(detail[0], next(counter), name)
    if kind == Nodetype.NAME:
        return _fill(store, detail, counter)
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        (sub_kind, sub_detail), length = detail
        count = length if kind == Nodetype.ARRAY else 3
        return [_fill_node(store, name, sub_kind, sub_detail, counter) for _ in range(count)]
    raise NotImplementedError(f"node type {kind!r}")


# --- rosbags -----------------------------------------------------------------------------------
def to_rosbags(store: Any, typename: str, tree: Tree) -> Any:
    """A rosbags message object (primitive arrays as numpy arrays of the exact dtype)."""
    cls = store.types[typename]
    kwargs: dict[str, Any] = {}
    for name, (kind, detail) in fields(store, typename):
        kwargs[name] = _to_rosbags_node(store, kind, detail, tree[name])
    return cls(**kwargs)


def _to_rosbags_node(store: Any, kind: Any, detail: Any, value: Any) -> Any:
    if kind == Nodetype.BASE:
        return value
    if kind == Nodetype.NAME:
        return to_rosbags(store, detail, value)
    (sub_kind, sub_detail), _length = detail
    if sub_kind == Nodetype.BASE and sub_detail[0] in DTYPES:
        return np.array(value, dtype=DTYPES[sub_detail[0]])
    return [_to_rosbags_node(store, sub_kind, sub_detail, item) for item in value]


# --- any object with attributes: rosbags, rclpy, mcap-ros2 decoded messages ---------------------
def to_tree(store: Any, typename: str, obj: Any) -> Tree:
    """The tree of a decoded message object of any of the three libraries."""
    tree: Tree = {}
    for name, (kind, detail) in fields(store, typename):
        tree[name] = _to_tree_node(store, kind, detail, getattr(obj, name))
    return tree


def _scalar(base: str, value: Any) -> Any:
    if base in ("float32", "float64"):
        return float(value)
    if base == "bool":
        return bool(value)
    if base == "string":
        return str(value)
    return int(value)


def _to_tree_node(store: Any, kind: Any, detail: Any, value: Any) -> Any:
    if kind == Nodetype.BASE:
        return _scalar(detail[0], value)
    if kind == Nodetype.NAME:
        return to_tree(store, detail, value)
    (sub_kind, sub_detail), _length = detail
    if sub_kind == Nodetype.BASE:
        if sub_detail[0] in ("float32", "float64"):
            # [float(v) for v in value] in one call (float32 widens exactly): whole bags of trees
            # spent most of their time here
            return np.asarray(value, dtype=np.float64).tolist()
        return [_scalar(sub_detail[0], item) for item in value]
    return [_to_tree_node(store, sub_kind, sub_detail, item) for item in value]


# --- rclpy -------------------------------------------------------------------------------------
def rclpy_class(typename: str) -> type:
    """The rosidl-generated Python class of ``pkg/msg/Name``."""
    package, interface, name = typename.split("/")
    return getattr(importlib.import_module(f"{package}.{interface}"), name)


def to_rclpy(store: Any, typename: str, tree: Tree) -> Any:
    """An rclpy message instance holding the tree's values."""
    msg = rclpy_class(typename)()
    for name, (kind, detail) in fields(store, typename):
        setattr(msg, name, _to_rclpy_node(store, kind, detail, tree[name]))
    return msg


def _to_rclpy_node(store: Any, kind: Any, detail: Any, value: Any) -> Any:
    if kind == Nodetype.BASE:
        return value
    if kind == Nodetype.NAME:
        return to_rclpy(store, detail, value)
    (sub_kind, sub_detail), _length = detail
    if sub_kind == Nodetype.BASE and sub_detail[0] in DTYPES and sub_detail[0] != "bool":
        return np.array(value, dtype=DTYPES[sub_detail[0]])
    return [_to_rclpy_node(store, sub_kind, sub_detail, item) for item in value]


# --- comparison --------------------------------------------------------------------------------
def differences(expected: Any, actual: Any, path: str = "") -> Iterator[str]:
    """Paths where two trees differ (floats exactly, NaN equal to NaN)."""
    if isinstance(expected, dict):
        if not isinstance(actual, dict) or expected.keys() != actual.keys():
            yield f"{path or '<root>'}: fields {sorted(expected)} != {actual!r}"
            return
        for key in expected:
            yield from differences(expected[key], actual[key], f"{path}.{key}" if path else key)
    elif isinstance(expected, list):
        if not isinstance(actual, list) or len(expected) != len(actual):
            yield f"{path}: {expected!r} != {actual!r}"
            return
        for index, (exp, act) in enumerate(zip(expected, actual)):
            yield from differences(exp, act, f"{path}[{index}]")
    elif isinstance(expected, float):
        same = isinstance(actual, float) and (
            expected == actual or (math.isnan(expected) and math.isnan(actual))
        )
        if not same:
            yield f"{path}: {expected!r} != {actual!r}"
    elif type(expected) is not type(actual) or expected != actual:
        yield f"{path}: {expected!r} != {actual!r}"


def assert_equal_trees(expected: Tree, actual: Tree, what: str = "") -> None:
    """Assert two trees are equal; the message lists every differing field."""
    diffs = list(differences(expected, actual))
    assert not diffs, f"{what}: {len(diffs)} field(s) differ:\n  " + "\n  ".join(diffs)


# --- rclpy messages from the field dicts of rover_stability.results.messages ---------------
#: How fill_message sets a field, by (message class, field name): found from the value the
#: field holds the first time, then reused (a message class's field types do not change).
_NESTED, _NDARRAY, _ARRAY, _LIST, _SCALAR = range(5)
_FIELD_KINDS: dict[tuple[type, str], tuple[int, Any]] = {}


def _field_kind(msg: Any, name: str) -> tuple[int, Any]:
    """(kind, detail) of msg's field `name`: detail is the ndarray dtype or the array typecode."""
    import array

    key = (type(msg), name)
    kind = _FIELD_KINDS.get(key)
    if kind is None:
        current = getattr(msg, name)
        if isinstance(current, np.ndarray):
            kind = (_NDARRAY, current.dtype)
        elif isinstance(current, array.array):
            kind = (_ARRAY, current.typecode)
        elif isinstance(current, list):
            kind = (_LIST, None)
        elif hasattr(type(current), "get_fields_and_field_types"):
            kind = (_NESTED, None)
        else:
            kind = (_SCALAR, None)
        _FIELD_KINDS[key] = kind
    return kind


def fill_message(msg: Any, fields: dict[str, Any]) -> Any:
    """Set the fields of an existing (e.g. rclpy) message from field values, recursively;
    returns msg. Sequences become the type the message already holds (array.array, numpy).
    A value that is not a dict for a nested message field (e.g. an rclpy std_msgs/Header) is
    set as it is. The field dicts of this module name every field of their message, so a message
    can be refilled for every cycle (rclpy serializes it on publish)."""
    import array

    for name, value in fields.items():
        kind, detail = _field_kind(msg, name)
        if isinstance(value, dict):
            fill_message(getattr(msg, name), value)
        elif kind == _NDARRAY:
            setattr(msg, name, np.asarray(value, dtype=detail))
        elif kind == _ARRAY:
            setattr(msg, name, array.array(detail, [float(v) for v in value]
                                           if detail in "fd" else [int(v) for v in value]))
        elif kind == _LIST:
            setattr(msg, name, [v.item() if isinstance(v, np.generic) else v for v in value])
        else:
            setattr(msg, name, value.item() if isinstance(value, np.generic) else value)
    return msg
