"""rosbag2 (MCAP) support through rosbags: the rover_stability_msgs and grid_map_msgs types for a
typestore (nav_msgs/Odometry is one of rosbags' own Jazzy types).

The message definitions are read at run time from the .msg files, first as installed
(``<sys.prefix>/share/<package>/msg``: by the msg build, or a grid_map_msgs of the
underlay), else from the source checkout (``msg_defs/<package>/msg``). The RIHS01 hashes
rosbags computes from them equal the ones rosidl generates (checked by test/test_messages.py and
test/test_grid_map_msgs.py), so bags written with this typestore carry the same type hashes as a
live ROS 2 graph.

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
#: The elevation-map interface (msg_defs/grid_map_msgs: upstream's GridMap and GridMapInfo).
GRID_MAP_PACKAGE = "grid_map_msgs"
#: Every interface package a typestore registers, in registration order.
MSG_PACKAGES = (MSG_PACKAGE, GRID_MAP_PACKAGE)


def msg_dir(package: str = MSG_PACKAGE) -> Path:
    """Directory holding the ``*.msg`` files of `package` (one of MSG_PACKAGES).

    ``<sys.prefix>/share/<package>/msg`` (installed by ``make setup``, or the underlay's) when it
    holds .msg files, else ``<repo>/msg_defs/<package>/msg``.
    """
    installed = Path(sys.prefix) / "share" / package / "msg"
    if any(installed.glob("*.msg")):
        return installed
    source = Path(__file__).resolve().parents[2] / "msg_defs" / package / "msg"
    if any(source.glob("*.msg")):
        return source
    raise FileNotFoundError(f"no {package} .msg files in {installed} or {source}")


def msg_type_names(directory: Path | None = None, package: str = MSG_PACKAGE) -> list[str]:
    """Full type names (``<package>/msg/Name``) of every .msg file, sorted."""
    folder = msg_dir(package) if directory is None else directory
    return [f"{package}/msg/{path.stem}" for path in sorted(folder.glob("*.msg"))]


def msg_types(directory: Path | None = None, package: str = MSG_PACKAGE) -> Typesdict:
    """The rosbags type definitions (``Typesdict``) parsed from every .msg file of `package`."""
    from rosbags.typesys import get_types_from_msg

    folder = msg_dir(package) if directory is None else directory
    types: Typesdict = {}
    for path in sorted(folder.glob("*.msg")):
        types.update(
            get_types_from_msg(path.read_text(encoding="utf-8"), f"{package}/msg/{path.stem}")
        )
    return types


@cache
def typestore() -> Typestore:
    """A ROS 2 Jazzy typestore with every type of MSG_PACKAGES registered.

    Cached: every call returns the same store (register further types into it only if every
    user may see them).
    """
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)  # not Stores.LATEST, which is Kilted
    for package in MSG_PACKAGES:
        store.register(msg_types(package=package))
    return store
