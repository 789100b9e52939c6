"""Embodied knowledge graph (update U, retriever V) and the KgNode.

The pure API (no rclpy, no torch until a MiniLM encoder is built) is re-exported here.
"""

from deder_kg_node.graph import EmbodiedKG, KGConfig
from deder_kg_node.retrieval import retrieve_subgraph, retrieve_with_config
from deder_kg_node.update import set_task, update_graph

__version__ = "0.1.0"
__all__ = ["EmbodiedKG", "KGConfig", "retrieve_subgraph", "retrieve_with_config", "set_task", "update_graph"]
