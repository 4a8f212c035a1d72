"""ament_python package: `colcon build` puts every executable in lib/walker_ros/."""

import runpy
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "walker_ros"
EXECUTABLES = runpy.run_path(f"{PACKAGE}/executables.py")["EXECUTABLES"]

setup(
    name=PACKAGE,
    version="0.6.0",
    packages=find_packages(exclude=["tests", "tests.*"]),
    package_data={PACKAGE: ["deployment/models/*.pt", "deployment/models/*.npz"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/msg_docs", [str(p) for p in sorted(Path("msg_docs").glob("*.md"))]),
        (f"share/{PACKAGE}/launch", [str(p) for p in sorted(Path("launch").glob("*.launch.py"))]),
        (f"share/{PACKAGE}/config", [str(p) for p in sorted(Path("config").glob("*.yaml"))]),
        (f"share/{PACKAGE}/rviz", ["rviz/walker.rviz"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="walker_ros developers",
    description="Gymnasium's BipedalWalker as a simulated ROS 2 robot.",
    license="MIT",
    entry_points={
        "console_scripts": [f"{exe} = walker_ros.nodes.entry:{exe}" for exe in EXECUTABLES]
        + ["walker-ros = walker_ros.cli:main"],
        "pytest11": ["walker_ros = walker_ros.testing"],
    },
)
