"""The colcon workspace build, the way a ROS user builds the two packages (docs/guide/monitor.md,
"In a colcon workspace"): the repository cloned into ``ws/src/rover_stability``, colcon from PyPI (pinned,
in the venv) lists ``rover_stability_msgs`` and ``grid_map_msgs`` (msg_defs/*, ament_cmake) and ``rover_stability``,
builds ``rover_stability`` (ament_python) into ``ws/install`` against the underlay (the venv, where make setup
built the two message packages with the same CMakeLists), and the node started from that install space's
setup script (``install/setup.sh``) imports the package from there and publishes margins equal to the
model's. The message package's own colcon build (its CMake and rosidl steps, ~1 min of both cores: what
make setup runs too) is the ``exhaustive`` test at the end.

One workspace per test session (the build is the slow part). The node runs the numpy
backend: the install space has no compiled kernel cache, and compiling it is not what is tested.
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import REPO_ROOT, unique_name

pytestmark = pytest.mark.ros

VENV_BIN = Path(sys.executable).parent
COLCON = VENV_BIN / "colcon"
BASE_PATHS = ["src/rover_stability", "src/rover_stability/msg_defs"]
#: What a clone holds that a workspace build needs (the rest: .venv, build/, bags/ are not copied).
_IGNORE = shutil.ignore_patterns(".venv", "build", "bags", ".git", "__pycache__", "*.egg-info", ".mypy_cache",
                                 ".ruff_cache", ".pytest_cache", "docs")


def _colcon_env(ws: Path) -> dict[str, str]:
    env = dict(os.environ)
    prefix = str(VENV_BIN.parent)
    # the venv is this workspace's underlay (what /opt/ros/jazzy/setup.bash is elsewhere)
    env.update(AMENT_PREFIX_PATH=prefix, CMAKE_PREFIX_PATH=prefix, PATH=f"{VENV_BIN}:{env.get('PATH', '')}")
    for k in ("PYTHONPATH", "COLCON_PREFIX_PATH"):
        env.pop(k, None)
    env["COLCON_HOME"] = str(ws / ".colcon_home")       # no user colcon config leaks in
    return env


def _build(ws: Path, base_paths: list[str], *selection: str) -> Path:
    """The clone in ws/src, colcon build of the packages found in `base_paths` that `selection`
    (colcon's own options) selects, against the venv as the underlay."""
    shutil.copytree(REPO_ROOT, ws / "src" / "rover_stability", ignore=_IGNORE, symlinks=True)
    start = time.monotonic()
    r = subprocess.run(
        [str(COLCON), "--log-base", "log", "build", "--base-paths", *base_paths, *selection,
         "--event-handlers", "console_direct+", "--cmake-args", "-DBUILD_TESTING=OFF",
         f"-DPython3_EXECUTABLE={sys.executable}"],
        cwd=ws, env=_colcon_env(ws), capture_output=True, text=True, timeout=900, check=False)
    print(f"\ncolcon build {' '.join(selection)}: {time.monotonic() - start:.1f} s")
    assert r.returncode == 0, f"colcon build failed:\n{r.stdout[-6000:]}\n{r.stderr[-3000:]}"
    return ws


def _reuse_kernel_cache(ws: Path) -> int:
    """The venv's compiled kernels (make setup's) for the install space's copy of the package:
    numba checks a cached kernel against its source file's modification time and size only, so
    the venv's cache files serve the install space's identical sources once those carry the venv's
    times. A node from the install space then starts without compiling (a colcon install's first
    start compiles ~60 s of kernels otherwise: docs/guide/monitor.md). Returns the files copied."""
    import filecmp

    import rover_stability

    venv_pkg = Path(rover_stability.__file__).parent            # the installed package (python -P)
    installed = sorted((ws / "install" / "rover_stability" / "lib").glob("python3*/site-packages/rover_stability"))
    assert len(installed) == 1, installed
    copied = 0
    for cached in sorted(venv_pkg.rglob("__pycache__/*.nb[ic]")):
        source = cached.parent.parent / (cached.name.split(".")[0] + ".py")
        target = installed[0] / source.relative_to(venv_pkg)
        if not (source.is_file() and target.is_file() and filecmp.cmp(source, target, shallow=False)):
            continue
        st = source.stat()
        os.utime(target, ns=(st.st_atime_ns, st.st_mtime_ns))
        (target.parent / "__pycache__").mkdir(exist_ok=True)
        shutil.copy2(cached, target.parent / "__pycache__" / cached.name)
        copied += 1
    return copied


@pytest.fixture(scope="session")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """rover_stability built by colcon; both message packages from the underlay (make setup built
    them into the venv), as on a stack that has them already; the venv's compiled kernels reused
    (_reuse_kernel_cache)."""
    ws = _build(tmp_path_factory.mktemp("colcon_ws"), ["src/rover_stability"])   # finds rover_stability alone
    assert _reuse_kernel_cache(ws) > 0
    return ws


def test_colcon_list_needs_both_base_paths(workspace: Path) -> None:
    env = _colcon_env(workspace)
    listed = subprocess.run([str(COLCON), "--log-base", "log", "list", "--names-only", "--base-paths", *BASE_PATHS],
                            cwd=workspace, env=env, capture_output=True, text=True, timeout=60, check=True)
    assert sorted(listed.stdout.split()) == ["grid_map_msgs", "rover_stability", "rover_stability_msgs"]
    plain = subprocess.run([str(COLCON), "--log-base", "log", "list", "--names-only", "--base-paths", "src"],
                           cwd=workspace, env=env, capture_output=True, text=True, timeout=60, check=True)
    assert plain.stdout.split() == ["rover_stability"]    # why docs/guide/monitor.md's command names both


def _sourced(ws: Path, command: str) -> list[str]:
    """sh: source the install space's setup script, then run `command`."""
    return ["sh", "-c", f". '{ws}/install/setup.sh' && {command}"]


def _imported_from(ws: Path) -> list[str]:
    code = ("import rover_stability, rover_stability_msgs.msg as m; "
            "print(rover_stability.__file__); print(m.__file__)")
    r = subprocess.run(_sourced(ws, f"'{sys.executable}' -c '{code}'"), env=_colcon_env(ws),
                       cwd=ws, capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr
    return r.stdout.split()


def test_install_space_provides_the_package_over_the_underlay(workspace: Path) -> None:
    paths = _imported_from(workspace)
    assert paths[0].startswith(str(workspace / "install" / "rover_stability")), paths
    assert paths[1].startswith(str(VENV_BIN.parent)), paths             # the underlay's messages
    assert (workspace / "install" / "rover_stability" / "share" / "rover_stability" / "config" / "rover.yaml").is_file()


@pytest.mark.exhaustive
def test_colcon_builds_the_message_package_too(tmp_path: Path) -> None:
    """Both packages built by colcon (grid_map_msgs ignored: on this underlay, as on a stack that
    maps its terrain): the install space provides rover_stability_msgs with its libraries."""
    ws = _build(tmp_path / "ws", BASE_PATHS, "--packages-ignore", "grid_map_msgs")
    paths = _imported_from(ws)
    assert paths[0].startswith(str(ws / "install" / "rover_stability")), paths
    assert paths[1].startswith(str(ws / "install" / "rover_stability_msgs")), paths
    libs = ws / "install" / "rover_stability_msgs" / "lib"
    assert sorted(libs.glob("librover_stability_msgs__rosidl_typesupport_*.so")), sorted(libs.iterdir())


def test_node_from_the_install_space_publishes_margins(workspace: Path, rclpy_context, tmp_path: Path) -> None:
    import rclpy
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import Quaternion, Vector3
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, JointState

    from rover_stability.model.frames import JOINTS
    from rover_stability.model.rover_model import ModelInput, RoverModel
    from rover_stability.model.rover_parameters import load_params
    from rover_stability_msgs.msg import StabilityMargin, TerrainContact

    tag = unique_name("colcon")
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        "input_reliability": "reliable", "input_depth": 100, "sync_policy": "stamp", "model_backend": "numpy"}}}))
    topics = {t: f"/{tag}/{t}" for t in ("joint_states", "imu/data", "terrain", "stability/margin")}
    remaps = " ".join(f"-r /{t}:={v}" for t, v in topics.items())
    node_bin = workspace / "install" / "rover_stability" / "lib" / "rover_stability" / "stability_monitor"
    assert node_bin.is_file()
    log = (tmp_path / "node.log").open("w")
    proc = subprocess.Popen(_sourced(workspace, f"exec '{node_bin}' --ros-args --params-file '{params_file}' "
                                                f"-r __node:={tag} {remaps}"),
                            env=_colcon_env(workspace) | {k: os.environ[k] for k in ("ROS_DOMAIN_ID",
                                                                                      "ROS_AUTOMATIC_DISCOVERY_RANGE")},
                            cwd=workspace, stdout=log, stderr=subprocess.STDOUT, text=True)
    node = rclpy.create_node(f"{tag}_driver", context=rclpy_context)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(node)
    try:
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        pubs = {"joint_states": node.create_publisher(JointState, topics["joint_states"], qos),
                "imu": node.create_publisher(Imu, topics["imu/data"], qos),
                "terrain": node.create_publisher(TerrainContact, topics["terrain"], qos)}
        got: list[StabilityMargin] = []
        node.create_subscription(StabilityMargin, topics["stability/margin"], got.append, qos)

        def spin_until(pred, timeout: float, what: str) -> None:
            deadline = time.monotonic() + timeout
            while not pred():
                if proc.poll() is not None or time.monotonic() > deadline:
                    pytest.fail(f"waiting for {what}; node log:\n{(tmp_path / 'node.log').read_text()}")
                ex.spin_once(timeout_sec=0.02)

        spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values())
                   and node.count_publishers(topics["stability/margin"]) >= 1, 90.0, "the node's endpoints")
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        q = np.zeros(12)
        q[4:8] = [math.pi / 4, -math.pi / 4, -math.pi / 4, math.pi / 4]      # Conf_0
        for k in range(5):
            ns = 2_000_000_000 + k * 20_000_000
            stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
            js = JointState(name=list(JOINTS), position=q.tolist(), velocity=[0.0] * 12)
            js.header.stamp = stamp
            imu = Imu(orientation=Quaternion(w=1.0), linear_acceleration=Vector3(z=3.63))
            imu.header.stamp = stamp
            ter = TerrainContact(ground_height=np.zeros(4))
            ter.header.stamp = stamp
            pubs["joint_states"].publish(js)
            pubs["terrain"].publish(ter)
            pubs["imu"].publish(imu)
            t_end = time.monotonic() + 0.03
            while time.monotonic() < t_end:
                ex.spin_once(timeout_sec=0.01)
        spin_until(lambda: len(got) >= 5, 30.0, "5 margins")
        # the running node is the install space's package (its message libraries the underlay's)
        maps = Path(f"/proc/{proc.pid}/maps").read_text()
        assert str(VENV_BIN.parent / "lib") in maps and "librover_stability_msgs" in maps
    finally:
        ex.shutdown()
        node.destroy_node()
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
        log.close()
    z = np.zeros((1, 4))
    expected = RoverModel(load_params(), backend="numpy").evaluate(ModelInput(
        q[None], np.zeros((1, 12)), np.zeros((1, 12)), z, z, z, np.zeros((1, 4), np.uint8),
        attitude=np.zeros((1, 3)), angular_velocity=np.zeros((1, 3)), angular_acceleration=np.zeros((1, 3)),
        linear_acceleration=np.zeros((1, 3))))
    assert got[0].level == 3                                    # UNKNOWN: estimating joint accelerations
    for m in got[1:]:
        assert m.level == 0, m.reason
        np.testing.assert_allclose(m.margin, expected.margin[0], rtol=0, atol=1e-9)
    text = (tmp_path / "node.log").read_text()
    assert "backend numpy" in text
