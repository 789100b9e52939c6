"""ament_python package deder_ros_common; also installs with pip (the version lives in package.xml only)."""

import re
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "deder_ros_common"
HERE = Path(__file__).resolve().parent
VERSION = re.search(r"<version>([^<]+)</version>", (HERE / "package.xml").read_text()).group(1)

setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/deder_ros_common"]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="rclpy glue shared by the DeDer nodes: QoS, parameters, /diagnostics, the inference lane, "
                "the executor and entry point, lifecycle helpers, the managed policy node and launch helpers.",
    license="MIT",
    entry_points={
        "console_scripts": [

        ],
    },
)
