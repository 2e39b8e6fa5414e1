"""A real Dask cluster on this machine: ``dask scheduler`` and ``dask worker`` processes bound
to 127.0.0.1 (the fleet benchmark's cluster; docs/guide/offline.md shows the same commands by hand).

Each process runs in its own process group and is stopped with SIGTERM, then SIGKILL, when the
context manager exits, also on an exception.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def dask_command() -> str:
    """The ``dask`` CLI of this interpreter's environment."""
    return str(Path(sys.executable).parent / "dask")


@contextmanager
def local_cluster(*, workers: int = 2, threads: int = 1, folder: Path | None = None,
                  timeout: float = 120.0) -> Iterator[str]:
    """Start a scheduler and `workers` worker processes (`threads` threads each, no nanny) on
    127.0.0.1; yields the scheduler address once every worker has joined."""
    from distributed import Client

    tmp = None
    if folder is None:
        tmp = tempfile.TemporaryDirectory(prefix="rover_stability_dask_")
        folder = Path(tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("PYTHONPATH", None)
    procs: list[subprocess.Popen[bytes]] = []
    logs = []

    def start(args: list[str], name: str) -> None:
        log = (folder / f"{name}.log").open("wb")
        logs.append(log)
        procs.append(subprocess.Popen([dask_command(), *args], cwd=folder, env=env, stdin=subprocess.DEVNULL,
                                      stdout=log, stderr=subprocess.STDOUT, start_new_session=True))

    scheduler_file = folder / "scheduler.json"
    address = ""
    try:
        start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
               "--scheduler-file", str(scheduler_file)], "scheduler")
        deadline = time.monotonic() + timeout
        while not address:
            if procs[0].poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("dask scheduler did not start: " + (folder / "scheduler.log").read_text())
            try:
                address = json.loads(scheduler_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.2)
        for i in range(workers):
            start(["worker", address, "--host", "127.0.0.1", "--nthreads", str(threads), "--no-nanny",
                   "--no-dashboard", "--name", f"worker{i}", "--local-directory", str(folder / f"w{i}")],
                  f"worker{i}")
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(workers, timeout=timeout)
        yield address
    finally:
        if address and procs[0].poll() is None:
            # ask the scheduler to close the workers and itself (a worker that has run tasks
            # takes over 10 s to leave on SIGTERM); signals below for whatever is left
            try:
                with Client(address, timeout="5s") as client:
                    client.shutdown()
            except (OSError, TimeoutError, RuntimeError):
                pass
            end = time.monotonic() + 5
            for p in procs:
                try:
                    p.wait(timeout=max(0.1, end - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        end = time.monotonic() + 10
        for p in procs:
            try:
                p.wait(timeout=max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
        for log in logs:
            log.close()
        if tmp is not None:
            tmp.cleanup()
