"""The installed package: console scripts, share files, CLI registry, test isolation helpers."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from conftest import REPO_ROOT, RESERVED_DOMAIN_ID, domain_id_for

import rover_stability
from rover_stability.cli import main as cli

BIN = Path(sys.executable).parent
SHARE = Path(sys.prefix) / "share"


def test_console_scripts_installed() -> None:
    for script in ("rover-stability", "stability_monitor"):
        path = BIN / script
        assert path.is_file() and os.access(path, os.X_OK), path


def test_rover_stability_version() -> None:
    result = subprocess.run(
        [str(BIN / "rover-stability"), "--version"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"rover-stability {rover_stability.__version__}"
    assert cli.main(["--version"]) == 0


def test_share_files_installed() -> None:
    share = SHARE / "rover_stability"
    assert (share / "package.xml").read_text() == (REPO_ROOT / "package.xml").read_text()
    assert (SHARE / "ament_index" / "resource_index" / "packages" / "rover_stability").is_file()
    assert (SHARE / "ament_index" / "resource_index" / "packages" / "rover_stability_msgs").is_file()
    for config in sorted((REPO_ROOT / "config").glob("*.yaml")):
        assert (share / "config" / config.name).read_text() == config.read_text(), config.name
    assert rover_stability.share_dir() == share


def test_installed_package_has_its_kernels_compiled(run_python: Callable[..., subprocess.CompletedProcess[str]],
                                                     tmp_path: Path) -> None:
    """make setup compiled the numba kernels into the installed copy's cache (rover_stability.model.kernel_cache),
    and the installed copy runs the numba backend."""
    installed_only = {"PYTHONPATH": ""}       # the installed copy, also when the tests run with PYTHONPATH=.
    result = run_python("import rover_stability, sys; print(rover_stability.__file__)", cwd=tmp_path,
                        env=installed_only)
    installed = Path(result.stdout.strip()).parent
    assert installed != REPO_ROOT / "rover_stability", "the child imported the source tree"
    assert sorted((installed / "model" / "__pycache__").glob("kernel.*.nbi")), (
        "no numba cache index in the installed package"
    )
    for layer, module in (("pipeline", "level_policy_kernel"), ("criteria", "time_to_tip_kernel"),
                          ("criteria", "criteria_kernel")):
        assert sorted((installed / layer / "__pycache__").glob(f"{module}.*.nbi")), f"{module} not compiled"
    warm = run_python(
        "import runpy; runpy.run_module('rover_stability.model.kernel_cache', run_name='__main__')",
        cwd=tmp_path,
        check=False,
        env=installed_only,
    )
    assert warm.returncode == 0, warm.stdout + warm.stderr
    assert f"{installed / '__init__.py'}: backend numba" in warm.stdout


def test_child_processes_import_the_parents_copy(tmp_path: Path, ros_env: dict[str, str]) -> None:
    """node_process.module_command/module_env children import the package the parent imported
    (here the source tree), from any working directory, and never a tree that is merely the cwd."""
    from rover_stability.ros.node_process import module_command, module_env

    decoy = tmp_path / "rover_stability"  # a package folder in the child's cwd: -P ignores it
    decoy.mkdir()
    (decoy / "__init__.py").write_text("raise ImportError('the decoy in the cwd was imported')\n")
    probe = tmp_path / "probe"
    probe.mkdir()
    (probe / "where.py").write_text("import rover_stability\nprint(rover_stability.__file__)\n")
    env = module_env({**ros_env, "PYTHONPATH": str(probe)})
    result = subprocess.run(module_command("where"), env=env, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert Path(result.stdout.strip()) == Path(rover_stability.__file__).resolve()


#: The subcommands of docs/CONTRACT.md, each with the module that must provide it.
CONTRACT_SUBCOMMANDS = {"scenarios": "scenarios", "evaluate": "evaluate", "replay": "replay", "report": "report",
                        "bench": "bench", "demo": "demo", "urdf": "urdf", "reindex": "reindex",
                        "advise": "advise"}


def test_cli_registry_has_every_contract_subcommand() -> None:
    """Each subcommand of the contract is registered by its own module of cli/commands (not a
    stand-in), and the parser dispatches to it."""
    commands = cli.registered()
    assert set(commands) == set(CONTRACT_SUBCOMMANDS)
    parser = cli.build_parser()
    for name, module in CONTRACT_SUBCOMMANDS.items():
        assert commands[name].run.__module__ == f"rover_stability.cli.commands.{module}"
        assert parser.parse_args([name]).command == name


def test_domain_ids_are_isolated(ros_domain_id: int) -> None:
    assert os.environ["ROS_DOMAIN_ID"] == str(ros_domain_id)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    # Every session salt maps every test into 1..100 without the reserved domain.
    for salt in ("1", "4242", "abc", "gw-run-7"):
        ids = {domain_id_for(f"test_x.py::test_{i}", "", salt) for i in range(300)}
        assert ids <= set(range(1, 101)) - {RESERVED_DOMAIN_ID}
    # Spread: 300 tests into 99 domains cover ~94 on average (sd ~2); a fixed salt makes the
    # count deterministic, so the bound does not depend on this session's pid.
    spread = {domain_id_for(f"test_x.py::test_{i}", "", "fixed-salt") for i in range(300)}
    assert len(spread) >= 85
    # The session salt changes the assignment: two sessions rarely share every domain.
    other = [domain_id_for(f"test_x.py::test_{i}", "", "other-salt") for i in range(300)]
    same = [domain_id_for(f"test_x.py::test_{i}", "", "fixed-salt") for i in range(300)]
    assert sum(a == b for a, b in zip(other, same)) < 30
    assert domain_id_for("a", "gw0") == domain_id_for("a", "gw0")


def test_child_process_gets_the_test_environment(
    ros_domain_id: int, run_python: Callable[..., subprocess.CompletedProcess[str]]
) -> None:
    result = run_python(
        "import os, sys; print(os.environ['ROS_DOMAIN_ID'], os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'], sys.prefix)"
    )
    domain, discovery, prefix = result.stdout.split()
    assert (int(domain), discovery, prefix) == (ros_domain_id, "LOCALHOST", sys.prefix)


def test_stability_monitor_imports_without_ros_path_variables() -> None:
    """No PYTHONPATH, AMENT_PREFIX_PATH or hand-set LD_LIBRARY_PATH is needed at run time."""
    code = "import rclpy, rover_stability_msgs.msg as m, rover_stability.ros.node as n; print(m.StabilityMargin.ALARM)"
    env = dict(os.environ)
    for name in ("PYTHONPATH", "AMENT_PREFIX_PATH", "LD_LIBRARY_PATH", "_ROS_WHEELS_BOOTSTRAP_COMPLETE"):
        env.pop(name, None)
    result = subprocess.run(
        [sys.executable, "-c", code],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        cwd="/",  # not the repo: the installed copy must import
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "2"


def test_package_xml_declares_every_ros_interface_the_package_imports() -> None:
    """Format 3, and an exec_depend (or a depend, which includes it) for every ROS interface
    package imported by the package's modules (``from X.msg import`` / ``from X.srv import``),
    plus lifecycle_msgs (rclpy.lifecycle)."""
    import re
    import xml.etree.ElementTree as ET

    root = ET.parse(REPO_ROOT / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    depends = {e.text for e in root.findall("exec_depend") + root.findall("depend")}
    imported = set()
    for path in (REPO_ROOT / "rover_stability").rglob("*.py"):
        imported |= set(re.findall(r"^\s*from (\w+)\.(?:msg|srv) import", path.read_text(encoding="utf-8"), re.M))
    assert {"builtin_interfaces", "rcl_interfaces", "sensor_msgs", "rover_stability_msgs"} <= imported
    wanted = imported | {"rclpy", "lifecycle_msgs"}
    assert wanted <= depends, f"missing exec_depend: {sorted(wanted - depends)}"


_NO_RUN_TIME_COMPILE = r"""
import dataclasses, importlib, json, sys
from pathlib import Path

import numba
from numba.core.registry import CPUDispatcher

from rover_stability.model import kernel_cache
from rover_stability.model.rover_model import RoverModel
from rover_stability.model.rover_parameters import load_params
from rover_stability.tools.bench import engine_figures
from rover_stability.tools.evaluate import run_bag

bag = Path(sys.argv[1])
params = load_params()
for convention in ("physical", "thesis"):
    run_bag(bag, convention=convention)                                 # the batch, parallel kernel
run_bag(bag, overrides={"attitude_source": "kinematic", "terrain_source": "topic"})
small = kernel_cache.warm_input(100)                                    # below the parallel threshold
for convention in ("physical", "thesis"):
    model = RoverModel(params, convention)
    model.evaluate(small)
    model.evaluate(dataclasses.replace(small, attitude=None))
steps = engine_figures.input_steps(120, params)                         # the node's engine, per cycle
for overrides in ({}, {"attitude_source": "kinematic"}, {"convention": "thesis"}):
    engine_figures.time_cycles(overrides, steps, 10)
modules = [f"rover_stability.model.{m}" for m in kernel_cache._COMPILED_MODULES] + [
    f"rover_stability.{layer}.{m}" for layer, m in kernel_cache._COMPILED_ELSEWHERE]
misses = {}
for name in modules:
    for attr, obj in vars(importlib.import_module(name)).items():
        if isinstance(obj, CPUDispatcher):
            n = sum(obj.stats.cache_misses.values())
            if n:
                misses[f"{name}.{attr}"] = [str(s) for s in obj.stats.cache_misses]
print(json.dumps(misses))
"""


def test_the_product_compiles_nothing_at_run_time(run_python: Callable[..., subprocess.CompletedProcess[str]],
                                                   tmp_path: Path) -> None:
    """Every compiled function the node and evaluate call (batch and per cycle, both conventions,
    the kinematic attitude, short and long inputs) was compiled by make setup for the argument
    types they pass: not one cache miss in the installed copy (a miss is a compile, seconds, in the
    middle of a node's cycles)."""
    import json

    bag = REPO_ROOT / "bags" / "thesis" / "case04_test3"
    result = run_python(_NO_RUN_TIME_COMPILE, str(bag), cwd=tmp_path, env={"PYTHONPATH": ""}, timeout=300)
    assert json.loads(result.stdout.strip().splitlines()[-1]) == {}
