"""Message schemas and JSON codecs, topic names, QoS profiles and prompt formats shared by the DeDer nodes and training (no rclpy, no torch)."""

from importlib.metadata import PackageNotFoundError, version

try:  # installed metadata: the repository's VERSION (a ROS package's package.xml repeats it)
    __version__ = version("deder_msgs_py")
except PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"
