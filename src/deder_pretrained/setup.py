"""ament_python package deder_pretrained; also installs with pip (the version lives in package.xml only)."""

import re
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "deder_pretrained"
HERE = Path(__file__).resolve().parent
VERSION = re.search(r"<version>([^<]+)</version>", (HERE / "package.xml").read_text()).group(1)

setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/deder_pretrained"]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="The pretrained-policy base of Phi_R and Phi_P: checkpoint directories and the sequence log-likelihood.",
    license="MIT",
)
