<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hopper_bringup</name>
  <version>0.2.0</version>
  <description>Bringup of a whole hopper graph (declarative graph, supervisor, evaluation), composition in one process, rosbag recording, bag analysis, drop tests and identification.</description>
  <maintainer email="hopper-suite@example.com">Hopper suite developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>hopper_msgs</exec_depend>
  <exec_depend>hopper_description</exec_depend>
  <exec_depend>hopper_ros</exec_depend>
  <exec_depend>hopper_sim</exec_depend>
  <exec_depend>hopper_hardware</exec_depend>
  <exec_depend>hopper_control</exec_depend>
  <exec_depend>hopper_planning</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip only (no rosdep key): foxglove-sdk, mcap (requirements.lock) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
