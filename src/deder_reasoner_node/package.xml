<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deder_reasoner_node</name>
  <version>0.1.0</version>
  <description>Reasoning-policy Phi_R (T5 + soft prompt pools + prompted attention Psi) and the ReasonerNode.</description>
  <maintainer email="maintainers@deder-ros.invalid">DeDer on ROS 2 maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>deder_msgs_py</exec_depend>
  <exec_depend>deder_task</exec_depend>
  <exec_depend>deder_ros_common</exec_depend>
  <exec_depend>deder_pretrained</exec_depend>
  <exec_depend>deder_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
