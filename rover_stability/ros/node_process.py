"""Start and stop a ``stability_monitor`` node as a child process (plain subprocess: no launch
package here). The child runs with this interpreter (``python -P -m rover_stability.ros.node``,
:func:`module_command`), so it gets the same venv, bootstrapper and PYTHONPATH, and inherits the
environment (ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE). Its output goes to a log file.

The child imports the same copy of this package as the parent (:func:`module_env`): with plain
``python -m`` a child started in a source tree's folder would import that tree instead of the
installed package, and compile its own numba kernels (tens of seconds) in its first cycle.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

from rover_stability.ros import dds_environment


def _die_with_parent() -> None:
    """preexec_fn: the child gets SIGTERM when the parent dies (Linux prctl PR_SET_PDEATHSIG),
    so a killed replay leaves no orphaned node behind."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass


#: The folder this package was imported from (site-packages, or a source tree's root).
PACKAGE_ROOT: Path = Path(__file__).resolve().parents[2]


def module_command(module: str, *args: str) -> list[str]:
    """``[python, -P, -m, module, *args]`` with this interpreter; -P keeps the working directory
    off sys.path (use with :func:`module_env`)."""
    return [sys.executable, "-P", "-m", module, *args]


def module_env(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """`env` (default os.environ) for a :func:`module_command` child that must import this same
    copy of the package: a source tree's root goes first on PYTHONPATH (an installed copy is
    found on its own)."""
    import site

    out = dict(os.environ if env is None else env)
    if str(PACKAGE_ROOT) not in {str(Path(p).resolve()) for p in site.getsitepackages()}:
        out["PYTHONPATH"] = os.pathsep.join(p for p in (str(PACKAGE_ROOT), out.get("PYTHONPATH", "")) if p)
    return out


def _ros_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


class NodeProcess:
    """A stability_monitor child process.

    params_file: ROS 2 params file (``--params-file``); parameters: ``-p name:=value``
    overrides (after the file, so they win)."""

    def __init__(self, params_file: Path, parameters: Mapping[str, Any] | None = None,
                 env: Mapping[str, str] | None = None, log_path: Path | None = None) -> None:
        self.command = module_command("rover_stability.ros.node", "--ros-args", "--params-file", str(params_file))
        for name, value in (parameters or {}).items():
            self.command += ["-p", f"{name}:={_ros_value(value)}"]
        self.env = module_env(env)
        dds_environment.localhost_only(self.env)
        self.env["PYTHONUNBUFFERED"] = "1"
        self._log: IO[bytes]
        if log_path is None:
            self._log = tempfile.TemporaryFile()
        else:
            self._log = open(log_path, "wb")  # noqa: SIM115 - closed in stop()
        self.process: subprocess.Popen[bytes] | None = None

    def start(self) -> NodeProcess:
        # own process group: a terminal's Ctrl-C reaches the replay, which then stops the node
        # itself after closing its recording (the node's last "inactive" margin is not recorded)
        self.process = subprocess.Popen(self.command, env=self.env, stdin=subprocess.DEVNULL,
                                        stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True,
                                        preexec_fn=_die_with_parent if sys.platform == "linux" else None)
        return self

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def returncode(self) -> int | None:
        return None if self.process is None else self.process.poll()

    def log_tail(self, lines: int = 20) -> str:
        """The last lines of the node's output."""
        try:
            self._log.flush()
            self._log.seek(0)
            text = self._log.read().decode("utf-8", errors="replace")
        except (OSError, ValueError):
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGINT (the node shuts down cleanly), then SIGKILL after `timeout` s. Returns the
        exit code."""
        p = self.process
        if p is not None and p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=timeout)
        return None if p is None else p.returncode

    def close(self) -> None:
        self.stop()
        try:
            self._log.close()
        except OSError:
            pass

    def __enter__(self) -> NodeProcess:
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.close()
