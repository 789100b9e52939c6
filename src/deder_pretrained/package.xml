<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deder_pretrained</name>
  <version>0.1.0</version>
  <description>The pretrained-policy base shared by Φ_R and Φ_P: self-validating checkpoint directories (safetensors + JSON, hashed in a manifest) and the sequence log-likelihood (torch only, no rclpy).</description>
  <maintainer email="maintainers@deder-ros.invalid">DeDer on ROS 2 maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>deder_msgs_py</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-safetensors</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
