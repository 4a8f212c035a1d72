"""An ament_python package: `ros2 run walker_heuristic heuristic_policy`."""

from setuptools import find_packages, setup

PACKAGE = "walker_heuristic"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="walker_ros developers",
    description="BipedalWalker's heuristic gait as a walker_ros policy node.",
    license="MIT",
    entry_points={"console_scripts": ["heuristic_policy = walker_heuristic.gait:main"]},
)
