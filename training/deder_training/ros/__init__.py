"""The ROS side of training: stack client, bring-up, simulator node, bag record/play (see docs/ros.md)."""
