"""ament_python setup for rover_stability (works with pip and with colcon)."""

from __future__ import annotations

import re
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE_NAME = "rover_stability"
HERE = Path(__file__).resolve().parent


def read_version() -> str:
    """The single version string, kept in rover_stability/__init__.py."""
    text = (HERE / PACKAGE_NAME / "__init__.py").read_text(encoding="utf-8")
    match = re.search(r'^__version__\s*=\s*"([^"]+)"', text, re.MULTILINE)
    if match is None:
        raise RuntimeError("__version__ not found in rover_stability/__init__.py")
    return match.group(1)


setup(
    name=PACKAGE_NAME,
    version=read_version(),
    packages=find_packages(exclude=["test", "test.*", "tools", "tools.*"]),
    data_files=[
        # ament index marker: lets ament_index find this package in the prefix.
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
        (f"share/{PACKAGE_NAME}/config", sorted(glob("config/*.yaml") + glob("config/*.rviz") + glob("config/*.json"))),
    ],
    # Dependencies are declared in package.xml (ROS) and pinned in requirements/ (PyPI):
    # the ROS wheels' names (ros-jazzy-*) are not what a rosdep/colcon build would use.
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    maintainer="rover_stability maintainers",
    maintainer_email="rover-stability@example.com",
    description="Tip-over stability monitor for a four-wheeled legged rover (ROS 2 Jazzy).",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "stability_monitor = rover_stability.ros.node:main",
            "stability_supervisor = rover_stability.ros.supervisor_node:main",
            "rover-stability = rover_stability.cli.main:main",
        ],
    },
)
