"""ament_python package vtrack_ros (also installable with pip)."""

from glob import glob

from setuptools import setup

PACKAGE = "vtrack_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[
        "vtrack_ros",
        "vtrack_ros.core",
        "vtrack_ros.vision",
        "vtrack_ros.nodes",
        "vtrack_ros.analysis",
        "vtrack_ros.commands",
        "sim_bridge",
    ],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", [f for f in glob("config/*") if "." in f]),
        (f"share/{PACKAGE}/config/trajectories", glob("config/trajectories/*.csv")),
        (f"share/{PACKAGE}/config/robots", glob("config/robots/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=["numpy", "pyyaml", "setuptools"],
    extras_require={"test": ["pytest", "pytest-timeout", "hypothesis", "ruff"]},
    zip_safe=True,
    maintainer="vtrack_ros developers",
    maintainer_email="vtrack@example.com",
    description="Visual tracking of a moving object with dynamic uncertainty (ROS 2)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "controller = vtrack_ros.nodes.controller_node:main",
            "vision = vtrack_ros.nodes.vision_node:main",
            "sim_bridge = sim_bridge.node:main",
            "recorder = vtrack_ros.nodes.recorder_node:main",
            "vtrack = vtrack_ros.cli:main",
        ],
    },
)
