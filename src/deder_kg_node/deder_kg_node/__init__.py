"""Embodied knowledge graph (update U, retriever V) and the KgNode."""

__version__ = "0.1.0"
