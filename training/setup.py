"""The offline DeDer training package (simulator, experts, teachers, distillation, evaluation, bags, CLI)."""

from setuptools import find_packages, setup

setup(
    name="deder_training",
    version="0.1.0",
    packages=find_packages(),
    python_requires=">=3.10",
    entry_points={"console_scripts": ["deder = deder_training.cli:main"]},
)
