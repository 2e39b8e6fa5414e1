"""rover_stability: tip-over stability of a four-wheeled legged rover.

The numpy model (params, frames, kinematics, dynamics, contact, stability, model, scenarios)
imports no ROS; the ROS 2 glue lives in :mod:`rover_stability.ros`, bags in
:mod:`rover_stability.bag.typestore`, the command line in :mod:`rover_stability.cli.main`.
"""

from __future__ import annotations

import sys
from pathlib import Path

__version__ = "0.1.0"

__all__ = ["__version__", "repo_root", "share_dir"]

PACKAGE_NAME = "rover_stability"


def repo_root() -> Path | None:
    """The source checkout this package is imported from, or None for a non-editable install."""
    root = Path(__file__).resolve().parent.parent
    return root if (root / "package.xml").is_file() and (root / "msg_defs" / "rover_stability_msgs").is_dir() else None


def share_dir() -> Path:
    """The package's share directory (package.xml, config/).

    ``<sys.prefix>/share/rover_stability`` as installed by ``make setup``; falls back to the
    source checkout. Unlike ``ament_index_python.get_package_share_directory`` it needs no
    AMENT_PREFIX_PATH (which nothing sets in a venv built from the PyPI wheels).
    """
    installed = Path(sys.prefix) / "share" / PACKAGE_NAME
    if (installed / "package.xml").is_file():
        return installed
    root = repo_root()
    if root is not None:
        return root
    raise FileNotFoundError(f"no share directory of {PACKAGE_NAME} under {sys.prefix}")
