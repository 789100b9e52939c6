"""Embodied knowledge graph (update U, retriever V) and the KgNode.

The pure API (no rclpy, no torch until a MiniLM encoder is built) is re-exported here.
"""

from importlib.metadata import PackageNotFoundError, version

from deder_kg_node.graph import EmbodiedKG, KGConfig
from deder_kg_node.retrieval import retrieve_subgraph, retrieve_with_config
from deder_kg_node.update import set_task, update_graph

try:  # installed metadata: the repository's VERSION (a ROS package's package.xml repeats it)
    __version__ = version("deder_kg_node")
except PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"
__all__ = ["EmbodiedKG", "KGConfig", "retrieve_subgraph", "retrieve_with_config", "set_task", "update_graph"]
