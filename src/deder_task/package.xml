<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deder_task</name>
  <version>0.1.0</version>
  <description>Task logic shared by the DeDer nodes and training: grounding a task's words to KG types, reading a human instruction, ALFWorld's goal templates and their conditions, and the plans that fit the goal (no rclpy, no torch).</description>
  <maintainer email="maintainers@deder-ros.invalid">DeDer on ROS 2 maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>deder_msgs_py</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
