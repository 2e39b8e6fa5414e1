"""Shared pytest fixtures and helpers (reuse them in every test that touches ROS or processes).

ROS isolation, applied to EVERY test automatically (autouse fixture ``ros_domain_id``):
  * ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: DDS never announces on the network;
  * ``ROS_DOMAIN_ID`` = :func:`domain_id_for` (session, xdist worker, test nodeid): 1..100,
    never 42 (the domain of .ci/run and ``make test`` themselves);
  * ``ROS_STATIC_PEERS``, ``ROS_LOCALHOST_ONLY`` removed; ``ROS_HOME`` defaults to build/ros_home
    (ROS logs stay in the clone).
  They are set in ``os.environ`` before the test body runs, so an ``rclpy.init()`` inside the
  test (or the ``rclpy_context`` fixture) and every child process use them. Do not call
  ``rclpy.init()`` at import/module scope: the domain would not be the test's.

Fixtures:
  ``ros_domain_id -> int``              the test's domain (autouse)
  ``ros_env -> dict[str, str]``         environment for child processes (copy of os.environ)
  ``rclpy_context -> rclpy.context.Context``  an initialised context, shut down afterwards;
                                         pass it on: ``rclpy.create_node(name, context=ctx)``,
                                         ``SingleThreadedExecutor(context=ctx)``
  ``run_python(code, *args, timeout=120, check=True, cwd=None) -> CompletedProcess[str]``
  ``spawn_python(code_or_script, *args, cwd=None) -> Popen[str]``  killed at teardown

Helpers (plain functions, importable as ``from conftest import ...``):
  :func:`domain_id_for`, :func:`unique_name`, :func:`child_env`, :func:`package_env`, :func:`python_command`,
  :data:`REPO_ROOT`, :data:`TEST_DIR`.

Child processes always run with ``sys.executable``, this venv's python: the ROS wheels'
bootstrapper (.pth) has set LD_LIBRARY_PATH for it and marks that with
``_ROS_WHEELS_BOOTSTRAP_COMPLETE=1``, which children inherit; a python of another venv would
then start without its bootstrap and fail to load the ROS libraries. And they import the
rover_stability this process imported (:func:`python_command`'s -P, :func:`package_env`), never
the source tree that happens to be their cwd (docs/testing.md).

Scheduling (docs/testing.md): ``make test`` runs each module on one xdist worker (``--dist
loadfile``), the modules longest first (:class:`_LongestModulesFirst`, test/scheduling.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
import zlib
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest
import scheduling

from rover_stability.ros import dds_environment
from rover_stability.ros.node_process import PACKAGE_ROOT, module_env

if TYPE_CHECKING:
    from rclpy.context import Context

REPO_ROOT: Path = Path(__file__).resolve().parent.parent
TEST_DIR: Path = Path(__file__).resolve().parent

#: The domain .ci/run and the Makefile use for themselves; tests never get it.
RESERVED_DOMAIN_ID = dds_environment.RESERVED_DOMAIN_ID
#: Domains handed to tests: 1..100 except the reserved one (Fast DDS: ids up to ~101 are safe).
TEST_DOMAIN_IDS: tuple[int, ...] = tuple(d for d in range(1, 101) if d != RESERVED_DOMAIN_ID)

#: Variables that would make DDS leave localhost or change the middleware.
_REMOVED_VARIABLES = dds_environment.REMOVED_VARIABLES


#: Differs between pytest sessions (shared by the xdist workers of one session), so that two
#: sessions running at once on one machine (two clones, two engineers) rarely share a domain.
SESSION_SALT: str = os.environ.get("PYTEST_XDIST_TESTRUNUID") or str(os.getpid())


def domain_id_for(nodeid: str, worker: str | None = None, salt: str | None = None) -> int:
    """The ROS_DOMAIN_ID of a test: a hash of (salt, xdist worker, nodeid) into 1..100 \\ {42}.

    Stable within a session (``salt`` defaults to :data:`SESSION_SALT`). Collisions with other
    tests or sessions stay possible (99 domains): give topics and node names a unique suffix
    (:func:`unique_name`) where a stray participant would matter.
    """
    worker_id = worker if worker is not None else os.environ.get("PYTEST_XDIST_WORKER", "")
    session = SESSION_SALT if salt is None else salt
    digest = zlib.crc32(f"{session}|{worker_id}|{nodeid}".encode())
    return TEST_DOMAIN_IDS[digest % len(TEST_DOMAIN_IDS)]


def unique_name(prefix: str) -> str:
    """``prefix`` + a suffix unique to this process and call: for topics and node names."""
    return f"{prefix}_{os.getpid()}_{uuid.uuid4().hex[:8]}"


def package_env(env: Mapping[str, str]) -> dict[str, str]:
    """``env`` for a child that must import the copy of rover_stability this process imported:
    when that copy is a source tree, its root first on PYTHONPATH (``node_process.module_env``;
    not twice); an installed copy is found on its own."""
    if str(PACKAGE_ROOT) in env.get("PYTHONPATH", "").split(os.pathsep):
        return dict(env)
    return module_env(env)


def child_env(
    domain_id: int | None = None, extra: Mapping[str, str] | None = None
) -> dict[str, str]:
    """Environment for a child process: os.environ with the ROS isolation variables applied, and
    the copy of rover_stability this process imported first on PYTHONPATH when it is a source tree
    (:func:`package_env`; with :func:`python_command`'s -P the child imports that copy).

    ``domain_id`` defaults to the current ``ROS_DOMAIN_ID`` (the test's, inside a test).
    """
    env = package_env(os.environ)
    dds_environment.localhost_only(env)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    if "ROS_DOMAIN_ID" not in env:
        raise RuntimeError("child_env: no ROS_DOMAIN_ID (use inside a test, or pass domain_id)")
    env.setdefault("ROS_HOME", str(REPO_ROOT / "build" / "ros_home"))
    env["PYTHONUNBUFFERED"] = "1"
    if extra:
        env.update(extra)
    return env


def python_command(code_or_script: str | os.PathLike[str], *args: str) -> list[str]:
    """``[sys.executable, script, *args]`` for a .py path (its folder, test/, is sys.path[0]), else
    ``[sys.executable, -P, -c, code]``: -P keeps the working directory (the repository root under
    ``make test``) off sys.path, so the child imports the same rover_stability as this process
    (with :func:`child_env`), not the source tree in the cwd, whose numba kernels a fresh clone has
    not compiled (about a minute of CPU in the first child that needs them)."""
    text = os.fspath(code_or_script)
    if text.endswith(".py") and Path(text).is_file():
        return [sys.executable, text, *args]
    return [sys.executable, "-P", "-c", text, *args]


@pytest.fixture(autouse=True)
def ros_domain_id(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> int:
    """The test's own ROS_DOMAIN_ID, applied (with LOCALHOST discovery) to os.environ."""
    domain_id = domain_id_for(request.node.nodeid)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    for name in _REMOVED_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    if "ROS_HOME" not in os.environ and "ROS_LOG_DIR" not in os.environ:
        monkeypatch.setenv("ROS_HOME", str(REPO_ROOT / "build" / "ros_home"))
    return domain_id


@pytest.fixture
def ros_env(ros_domain_id: int) -> dict[str, str]:
    """Environment for child processes of this test."""
    return child_env(ros_domain_id)


@pytest.fixture
def rclpy_context(ros_domain_id: int) -> Iterator[Context]:
    """An initialised rclpy context on the test's domain; shut down after the test."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


@pytest.fixture
def run_python(ros_env: dict[str, str]) -> Callable[..., subprocess.CompletedProcess[str]]:
    """Run a child python (code string or .py path) to completion with the test's ROS env."""

    def run(
        code_or_script: str | os.PathLike[str],
        *args: str,
        timeout: float = 120.0,
        check: bool = True,
        cwd: str | os.PathLike[str] | None = None,
        env: Mapping[str, str] | None = None,
    ) -> subprocess.CompletedProcess[str]:
        result = subprocess.run(
            python_command(code_or_script, *args),
            env={**ros_env, **(env or {})},
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
        if check and result.returncode != 0:
            raise AssertionError(
                f"child python exited {result.returncode}\n--- stdout\n{result.stdout}"
                f"\n--- stderr\n{result.stderr}"
            )
        return result

    return run


@pytest.fixture
def spawn_python(ros_env: dict[str, str]) -> Iterator[Callable[..., subprocess.Popen[str]]]:
    """Start a background child python (stdout/stderr piped, text); killed at teardown."""
    processes: list[subprocess.Popen[str]] = []

    def spawn(
        code_or_script: str | os.PathLike[str],
        *args: str,
        cwd: str | os.PathLike[str] | None = None,
        env: Mapping[str, str] | None = None,
        **popen_kwargs: Any,
    ) -> subprocess.Popen[str]:
        process = subprocess.Popen(
            python_command(code_or_script, *args),
            env={**ros_env, **(env or {})},
            cwd=cwd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            **popen_kwargs,
        )
        processes.append(process)
        return process

    yield spawn
    for process in processes:
        if process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(timeout=10)
        for stream in (process.stdout, process.stderr):
            if stream is not None:
                stream.close()


# --- a real Dask cluster on localhost, shared by the tests of a module ---------------------------
#: Module scope, not session: one cluster per session as long as one module uses it (test_fleet;
#: ``--dist loadfile`` runs a module on one worker), stopped after that module's last test. Kept
#: to the session's end it idled for minutes on a busy machine: the scheduler's and the workers'
#: heartbeats took ~34 s of CPU in one `make test`.
@pytest.fixture(scope="module")
def dask_scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The address of a real ``dask scheduler`` with two ``dask worker`` processes (one thread
    each, no nanny), all bound to 127.0.0.1 and started once per module that uses it
    (rover_stability.tools.dask_cluster.local_cluster: own process groups, SIGTERM then SIGKILL
    at teardown). The workers import the installed package (``make setup`` installs it)."""
    from rover_stability.tools.dask_cluster import local_cluster

    with local_cluster(workers=2, threads=1, folder=tmp_path_factory.mktemp("dask")) as address:
        yield address


#: Fixtures that start rclpy or a DDS participant (in this process or a child).
_DDS_FIXTURES = frozenset({"rclpy_context", "ros_env", "monitors", "driver_for"})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """One rule for the `ros` marker: every test that uses a DDS fixture or lives in test/ros."""
    del config
    ros_dir = TEST_DIR / "ros"
    for item in items:
        fixtures = set(getattr(item, "fixturenames", ()))
        if fixtures & _DDS_FIXTURES or ros_dir in Path(str(item.path)).parents:
            item.add_marker(pytest.mark.ros)


class _LongestModulesFirst:
    """The modules longest first (test/scheduling.py): ``make test``'s workers take them in this
    order (``--dist loadfile --no-loadscope-reorder``). trylast: after pytest's own reordering (the
    variants of parametrized fixtures) and the deselection."""

    @pytest.hookimpl(trylast=True)
    def pytest_collection_modifyitems(self, items: list[pytest.Item]) -> None:
        text = (scheduling.DURATIONS_FILE.read_text(encoding="utf-8")
                if scheduling.DURATIONS_FILE.is_file() else "")
        order = scheduling.longest_modules_first([item.nodeid for item in items], scheduling.read_durations(text))
        items[:] = [items[i] for i in order]


def pytest_configure(config: pytest.Config) -> None:
    config.pluginmanager.register(_LongestModulesFirst(), "rover_stability_longest_modules_first")
