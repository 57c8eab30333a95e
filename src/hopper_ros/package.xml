<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hopper_ros</name>
  <version>0.2.0</version>
  <description>ROS 2 plumbing shared by the hopper nodes: declared parameters, QoS profiles, one shutdown path for plain and lifecycle nodes, and the shared message conversions.</description>
  <maintainer email="hopper-suite@example.com">Hopper suite developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>hopper_msgs</exec_depend>
  <exec_depend>hopper_description</exec_depend>

  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
