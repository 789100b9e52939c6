"""Offline side of DeDer: simulator, expert data, rationale dataset, distillation, evaluation, bags."""

from importlib.metadata import PackageNotFoundError, version

try:  # installed metadata: the repository's VERSION (a ROS package's package.xml repeats it)
    __version__ = version("deder_training")
except PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"
