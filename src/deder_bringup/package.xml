<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deder_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the whole DeDer stack: the launch file that starts kg_node, reasoner_node and planner_node together on one checkpoint.</description>
  <maintainer email="maintainers@deder-ros.invalid">DeDer on ROS 2 maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>deder_kg_node</exec_depend>
  <exec_depend>deder_reasoner_node</exec_depend>
  <exec_depend>deder_planner_node</exec_depend>
  <exec_depend>deder_ros_common</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
