<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deder_msgs_py</name>
  <version>0.1.0</version>
  <description>Message schemas, their JSON codecs and typed-message conversions (deder_interfaces), topic names, QoS profiles and prompt formats shared by the DeDer nodes and training (no rclpy, no torch).</description>
  <maintainer email="maintainers@deder-ros.invalid">DeDer on ROS 2 maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>deder_interfaces</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
