"""NodeHealth's counting and logging, on a stand-in node (no ROS graph)."""


def test_malformed_input_is_logged_once_per_kind_of_error() -> None:
    """JSON error texts carry positions; 200 broken payloads of two kinds give two log lines, all counted."""
    import json

    from deder_ros_common.health import NodeHealth, reason_kind

    class _Logger:
        def __init__(self) -> None:
            self.lines: list[str] = []

        def warning(self, text: str) -> None:
            self.lines.append(text)

    class _Node:  # the two rclpy calls NodeHealth makes, and its logger
        logger = _Logger()

        def create_publisher(self, *args, **kwargs):
            return None

        def create_timer(self, *args, **kwargs):
            return None

        def get_logger(self):
            return self.logger

    node = _Node()
    health = NodeHealth(node, "ckpt", 1.0)
    for i in range(100):
        try:
            json.loads("{" + " " * i + "oops")
        except json.JSONDecodeError as err:
            health.reject("/deder/kg", f"invalid JSON ({err})")
        health.reject("/deder/observation", f"{5000 + i} characters exceeds the limit of 4096")
    assert health.rejected == {"/deder/kg": 100, "/deder/observation": 100}
    assert len(node.logger.lines) == 2, node.logger.lines
    assert reason_kind("line 1 column 5 (char 4)") == reason_kind("line 3 column 17 (char 40)")
