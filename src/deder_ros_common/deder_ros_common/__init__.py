"""rclpy glue shared by the three DeDer nodes, one concern per module.

- ``qos``: rclpy QoS profiles built from ``deder_msgs_py.topics``.
- ``subscriptions``: ``/deder/task`` read with both durabilities, each sample handled once.
- ``param_spec``: ``ParamSpec`` and its validators (plain data, no rclpy).
- ``parameters``: declaring and validating a node's parameters, at start-up and on every later set.
- ``health``: ``NodeHealth``, the traffic counts a node publishes on ``/diagnostics``.
- ``slots``: the (episode, step) gate and the latest-input slot (plain logic, no rclpy).
- ``lane``: ``InferenceLane``, a node's inference callback group entered directly when idle.
- ``executor``: ``handoff_executor``, the leader/follower multi-threaded executor the nodes spin on.
- ``entry``: ``StartupError`` and the Jazzy entry-point shape (``run_nodes``, ``exit_with``).
- ``lifecycle``: helpers for managed nodes (state label, autostart, failed transitions, /diagnostics).
- ``managed_policy``: ``ManagedPolicyNode``, the lifecycle of a node that serves one policy checkpoint.
- ``launch_files``: what the per-node launch files share (needs Jazzy's ``launch`` / ``launch_ros``).
"""

from importlib.metadata import PackageNotFoundError, version

try:  # installed metadata: the repository's VERSION (a ROS package's package.xml repeats it)
    __version__ = version("deder_ros_common")
except PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"
