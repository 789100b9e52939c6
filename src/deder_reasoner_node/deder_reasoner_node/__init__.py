"""Reasoning-policy Phi_R (T5 + soft prompt pools + prompted attention Psi) and the ReasonerNode."""

from importlib.metadata import PackageNotFoundError, version

try:  # installed metadata: the repository's VERSION (a ROS package's package.xml repeats it)
    __version__ = version("deder_reasoner_node")
except PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"
