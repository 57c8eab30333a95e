<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hopper_control</name>
  <version>0.2.0</version>
  <description>Phase estimator, trajectory playback/PD controller and Poincare monitor of the hopper (ROS-free cores) with their thin nodes, and the trajectory file format.</description>
  <maintainer email="hopper-suite@example.com">Hopper suite developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>hopper_msgs</exec_depend>
  <exec_depend>hopper_description</exec_depend>
  <exec_depend>hopper_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
