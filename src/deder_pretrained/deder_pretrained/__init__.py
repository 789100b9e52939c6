"""The pretrained-policy base of Φ_R and Φ_P: checkpoint directories, the policy base class, L's likelihood."""

from importlib.metadata import PackageNotFoundError, version

try:  # installed metadata: the repository's VERSION (a ROS package's package.xml repeats it)
    __version__ = version("deder_pretrained")
except PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"
