"""The layering of docs/ARCHITECTURE.md, checked on the source: no module imports a layer below
its own (also not inside a function), and the ROS-free layers import no ROS Python package."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import rover_stability

PACKAGE = Path(rover_stability.__file__).resolve().parent
#: The layers in order, in tiers: a module may import its own tier and those before it
#: (results and bag are one tier: the results table reads output bags, bags carry results).
TIERS: tuple[tuple[str, ...], ...] = (("model",), ("criteria",), ("scenarios",), ("pipeline",), ("advisor",),
                                      ("results", "bag"),
                                      ("supervisor",), ("ros",), ("tools",), ("cli",))
TIER = {layer: k for k, tier in enumerate(TIERS) for layer in tier}
LAYERS = tuple(TIER)
#: Top-level names of the ROS Python packages (rclpy, the message and interface packages).
ROS_PACKAGES = ("rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs",
                "diagnostic_msgs", "std_srvs", "visualization_msgs", "lifecycle_msgs", "rover_stability_msgs")
#: Layers that import no ROS package at all (the model, and what the offline tools run on).
ROS_FREE = ("model", "criteria", "scenarios", "pipeline", "advisor", "results", "bag", "supervisor")


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _layer(path: Path) -> str | None:
    rel = path.relative_to(PACKAGE).parts
    return rel[0] if len(rel) > 1 and rel[0] in LAYERS else None


def _imports(path: Path) -> list[str]:
    """Every module name the file imports, at any depth (absolute imports only: the package uses
    no relative ones)."""
    names: list[str] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}: relative import"
            names.append(node.module or "")
    return names


def test_no_module_imports_a_later_layer() -> None:
    upward = []
    for path in _modules():
        own = _layer(path)
        if own is None:
            continue
        for name in _imports(path):
            parts = name.split(".")
            if parts[0] == "rover_stability" and len(parts) > 1 and parts[1] in LAYERS:
                if TIER[parts[1]] > TIER[own]:
                    upward.append(f"{path.relative_to(PACKAGE)} imports {name}")
    assert not upward, "\n".join(upward)


def test_ros_free_layers_import_no_ros_package() -> None:
    found = []
    for path in _modules():
        if _layer(path) in ROS_FREE:
            found += [f"{path.relative_to(PACKAGE)} imports {n}" for n in _imports(path)
                      if n.split(".")[0] in ROS_PACKAGES]
    assert not found, "\n".join(found)


@pytest.mark.parametrize("module", ["rover_stability.tools.evaluate", "rover_stability.tools.report",
                                    "rover_stability.cli.commands.scenarios", "rover_stability.model.rover_model"])
def test_offline_tools_load_no_ros_package(module: str) -> None:
    """Imported (and, for evaluate, its settings loaded) in a fresh interpreter: no ROS package
    is in sys.modules afterwards."""
    code = (f"import sys, importlib; importlib.import_module({module!r}); "
            "from rover_stability.pipeline.monitor_settings import node_settings; node_settings(); "
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {ROS_PACKAGES!r}))")
    result = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]", result.stdout
