"""ament_python package deder_msgs_py; also installs with pip (the version lives in package.xml only)."""

import re
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "deder_msgs_py"
HERE = Path(__file__).resolve().parent
VERSION = re.search(r"<version>([^<]+)</version>", (HERE / "package.xml").read_text()).group(1)

setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/deder_msgs_py"]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="Message schemas and JSON codecs, topic names, QoS profiles and prompt formats shared by the DeDer nodes and training (no rclpy, no torch).",
    license="MIT",
    entry_points={
        "console_scripts": [

        ],
    },
)
