"""The offline DeDer training package (simulator, experts, teachers, distillation, evaluation, bags, CLI)."""

from pathlib import Path

from setuptools import find_packages, setup

# The project's one version: the repository's VERSION file (the ROS packages' package.xml spell it too,
# as ROS requires; tests/test_version.py keeps them equal).
VERSION = (Path(__file__).resolve().parent.parent / "VERSION").read_text().strip()

setup(
    name="deder_training",
    version=VERSION,
    packages=find_packages(),
    python_requires=">=3.10",
    entry_points={"console_scripts": ["deder = deder_training.cli:main"]},
)
