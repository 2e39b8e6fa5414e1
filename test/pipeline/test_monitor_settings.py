"""monitor_settings' params-file loading: libyaml and the content cache give the values the file
holds now (an edited file counts) and a fresh dict each time."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from rover_stability.pipeline import monitor_settings as ms


def _write(path: Path, warn: float) -> Path:
    path.write_text(f"stability_monitor:\n  ros__parameters:\n    level_warn: {warn}\n"
                    "    joint_names: [a, b]\n", encoding="utf-8")
    return path


def test_params_file_values_follow_the_file(tmp_path: Path) -> None:
    path = _write(tmp_path / "p.yaml", 0.07)
    first = ms.params_file_values(path)
    assert first == {"level_warn": 0.07, "joint_names": ["a", "b"]}
    first["joint_names"].append("c")                        # the caller's copy
    assert ms.params_file_values(path)["joint_names"] == ["a", "b"]
    _write(path, 0.08)                                       # edited: the new content
    assert ms.params_file_values(path)["level_warn"] == 0.08


def test_shipped_params_file_parses_as_safe_load() -> None:
    """libyaml's loader reads the shipped file as PyYAML's SafeLoader does."""
    path = ms.default_params_file()
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert ms.params_file_values(path) == doc[ms.NODE_NAME]["ros__parameters"]


def test_params_file_without_section(tmp_path: Path) -> None:
    path = tmp_path / "other.yaml"
    path.write_text("other_node:\n  ros__parameters: {}\n", encoding="utf-8")
    with pytest.raises(ValueError, match="no 'stability_monitor: ros__parameters:' section"):
        ms.params_file_values(path)
