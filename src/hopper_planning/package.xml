<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hopper_planning</name>
  <version>0.2.0</version>
  <description>Offline motion planning and analysis of the hopper: trajectory optimization (CasADi + IPOPT), paper reproduction, playback analysis, return maps and parameter identification. Never loaded by a node.</description>
  <maintainer email="hopper-suite@example.com">Hopper suite developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hopper_description</exec_depend>
  <exec_depend>hopper_sim</exec_depend>
  <exec_depend>hopper_control</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>casadi-pip</exec_depend>

  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip only (no rosdep key): dask, distributed (requirements.lock) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
