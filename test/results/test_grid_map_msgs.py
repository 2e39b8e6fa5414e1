"""grid_map_msgs (msg_defs/grid_map_msgs): the upstream ROS 2 Jazzy definitions, so that a real
elevation-map publisher's GridMap matches ours.

* the .msg files are the text of ANYbotics/grid_map's branch jazzy (commit 7ba25bd, 2.2.1),
  checked by their SHA-256;
* no published RIHS01 value of the Jazzy package is at hand, so the hash is checked against a
  build of that text: the RIHS01 hashes rosidl generated when `make setup` built the package (or
  those of an underlay's grid_map_msgs) equal the ones rosbags computes from the .msg files (the
  typestore that evaluate reads bags with); the hash covers names and types only, not comments.
"""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import pytest
from conftest import REPO_ROOT

from rover_stability.bag.typestore import GRID_MAP_PACKAGE, msg_dir, typestore

SOURCE = REPO_ROOT / "msg_defs" / GRID_MAP_PACKAGE / "msg"
INSTALLED = Path(sys.prefix) / "share" / GRID_MAP_PACKAGE / "msg"
#: sha256 of `git show 7ba25bdd55e80c5127229ebf552fa5e487336e67:grid_map_msgs/msg/<name>.msg`.
UPSTREAM_SHA256 = {
    "GridMap": "d97037fa2c0b9689a7a0d6700b788719f5ee848e31f73bba867962afc8643e93",
    "GridMapInfo": "ee8178db674ef110eb26ff17ba9b929d335cc631f27be0018980827933d0d6b3",
}


@pytest.mark.parametrize("name", sorted(UPSTREAM_SHA256))
def test_source_is_the_upstream_jazzy_text(name: str) -> None:
    assert hashlib.sha256((SOURCE / f"{name}.msg").read_bytes()).hexdigest() == UPSTREAM_SHA256[name]
    assert sorted(p.stem for p in SOURCE.glob("*.msg")) == sorted(UPSTREAM_SHA256)


@pytest.mark.parametrize("name", sorted(UPSTREAM_SHA256))
def test_rihs01_of_the_build_equals_rosbags(name: str) -> None:
    assert msg_dir(GRID_MAP_PACKAGE) == INSTALLED, "make setup did not install grid_map_msgs"
    data = json.loads((INSTALLED / f"{name}.json").read_text(encoding="utf-8"))
    hashes = {item["type_name"]: item["hash_string"] for item in data["type_hashes"]}
    store = typestore()
    typename = f"{GRID_MAP_PACKAGE}/msg/{name}"
    assert hashes[typename].startswith("RIHS01_")
    for ref, expected in hashes.items():          # the type and every type it references
        assert store.hash_rihs01(ref) == expected, ref


def test_field_names_and_types() -> None:
    """The issue's field list, as the typestore parsed it."""
    fields = {f[0]: f[1] for f in typestore().fielddefs["grid_map_msgs/msg/GridMap"][1]}
    assert list(fields) == ["header", "info", "layers", "basic_layers", "data", "outer_start_index",
                            "inner_start_index"]
    info = [f[0] for f in typestore().fielddefs["grid_map_msgs/msg/GridMapInfo"][1]]
    assert info == ["resolution", "length_x", "length_y", "pose"]
