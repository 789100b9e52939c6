"""Planning-policy Phi_P (GPT-2) and the PlannerNode."""

from importlib.metadata import PackageNotFoundError, version

try:  # installed metadata: the repository's VERSION (a ROS package's package.xml repeats it)
    __version__ = version("deder_planner_node")
except PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"
