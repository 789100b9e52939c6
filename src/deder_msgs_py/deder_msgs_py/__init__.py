"""Message schemas and JSON codecs, topic names, QoS profiles and prompt formats shared by the DeDer nodes and training (no rclpy, no torch)."""

__version__ = "0.1.0"
