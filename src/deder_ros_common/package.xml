<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deder_ros_common</name>
  <version>0.1.0</version>
  <description>rclpy glue shared by the DeDer nodes: QoS profiles, parameter declaration and validation, /diagnostics health, the inference lane, the executor and entry point, lifecycle helpers, the managed policy node and launch helpers.</description>
  <maintainer email="maintainers@deder-ros.invalid">DeDer on ROS 2 maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>deder_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
