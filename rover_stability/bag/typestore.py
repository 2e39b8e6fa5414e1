"""rosbag2 (MCAP) support through rosbags: the rover_stability_msgs types for a typestore.

The message definitions are read at run time from the .msg files, first as installed by the
msg build (``<sys.prefix>/share/rover_stability_msgs/msg``), else from the source checkout
(``msg_defs/msg``). The RIHS01 hashes rosbags computes from them equal the ones rosidl
generates (checked by test/test_messages.py), so bags written with this typestore carry the
same type hashes as a live ROS 2 graph.

Bag reading/writing helpers are added to this module by the bag work item.
"""

from __future__ import annotations

import sys
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rosbags.interfaces.typing import Typesdict
    from rosbags.typesys.store import Typestore

MSG_PACKAGE = "rover_stability_msgs"


def msg_dir() -> Path:
    """Directory holding the rover_stability_msgs ``*.msg`` files.

    ``<sys.prefix>/share/rover_stability_msgs/msg`` (installed by ``make setup``) when it holds
    .msg files, else ``<repo>/msg_defs/msg``.
    """
    installed = Path(sys.prefix) / "share" / MSG_PACKAGE / "msg"
    if any(installed.glob("*.msg")):
        return installed
    source = Path(__file__).resolve().parents[2] / "msg_defs" / "msg"
    if any(source.glob("*.msg")):
        return source
    raise FileNotFoundError(f"no {MSG_PACKAGE} .msg files in {installed} or {source}")


def msg_type_names(directory: Path | None = None) -> list[str]:
    """Full type names (``rover_stability_msgs/msg/Name``) of every .msg file, sorted."""
    folder = msg_dir() if directory is None else directory
    return [f"{MSG_PACKAGE}/msg/{path.stem}" for path in sorted(folder.glob("*.msg"))]


def msg_types(directory: Path | None = None) -> Typesdict:
    """The rosbags type definitions (``Typesdict``) parsed from every .msg file."""
    from rosbags.typesys import get_types_from_msg

    folder = msg_dir() if directory is None else directory
    types: Typesdict = {}
    for path in sorted(folder.glob("*.msg")):
        types.update(
            get_types_from_msg(path.read_text(encoding="utf-8"), f"{MSG_PACKAGE}/msg/{path.stem}")
        )
    return types


@cache
def typestore() -> Typestore:
    """A ROS 2 Jazzy typestore with every rover_stability_msgs type registered.

    Cached: every call returns the same store (register further types into it only if every
    user may see them).
    """
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)  # not Stores.LATEST, which is Kilted
    store.register(msg_types())
    return store
