<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deder_interfaces</name>
  <version>0.1.0</version>
  <description>Typed messages, services and the task action of the DeDer planning stack: KnowledgeGraph,
    RationaleSet, PlanInfo, StartEpisode, ReportOutcome and RunTask.</description>
  <maintainer email="maintainers@deder-ros.invalid">DeDer on ROS 2 maintainers</maintainer>
  <license>MIT</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
