"""ament_python package deder_reasoner_node; also installs with pip (the version lives in package.xml only)."""

import re
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "deder_reasoner_node"
HERE = Path(__file__).resolve().parent
VERSION = re.search(r"<version>([^<]+)</version>", (HERE / "package.xml").read_text()).group(1)

setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/deder_reasoner_node"]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("share/" + PACKAGE + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="Reasoning-policy Phi_R (T5 + soft prompt pools + prompted attention Psi) and the ReasonerNode.",
    license="MIT",
    entry_points={
        "console_scripts": [
            "reasoner_node = deder_reasoner_node.reasoner_node:main"
        ],
    },
)
