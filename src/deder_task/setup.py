"""ament_python package deder_task; also installs with pip (the version lives in package.xml only)."""

import re
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "deder_task"
HERE = Path(__file__).resolve().parent
VERSION = re.search(r"<version>([^<]+)</version>", (HERE / "package.xml").read_text()).group(1)

setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/deder_task"]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="Task logic shared by the DeDer nodes and training: task grounding, goal templates, the plans that fit the goal.",
    license="MIT",
    entry_points={
        "console_scripts": [

        ],
    },
)
