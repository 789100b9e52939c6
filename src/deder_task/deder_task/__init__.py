"""Task logic shared by the DeDer nodes and training: grounding a task's words to KG types, reading a human
instruction, ALFWorld's goal templates and what the KG must show of them, and the plans that fit the goal
(no rclpy, no torch)."""

from importlib.metadata import PackageNotFoundError, version

try:  # installed metadata: the repository's VERSION (a ROS package's package.xml repeats it)
    __version__ = version("deder_task")
except PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"
