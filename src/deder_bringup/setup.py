"""ament_python package deder_bringup (launch files only); also installs with pip (the version lives in
package.xml only)."""

import re
from glob import glob
from pathlib import Path

from setuptools import setup

PACKAGE = "deder_bringup"
HERE = Path(__file__).resolve().parent
VERSION = re.search(r"<version>([^<]+)</version>", (HERE / "package.xml").read_text()).group(1)

setup(
    name=PACKAGE,
    version=VERSION,
    packages=[],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/deder_bringup"]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="Bring-up of the whole DeDer stack: the launch file that starts kg_node, reasoner_node and planner_node together.",
    license="MIT",
)
