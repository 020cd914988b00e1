<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fes_control</name>
  <version>0.1.0</version>
  <description>Phase supervisor and the controllers of the FES literature for standing up, standing and sitting down (open loop, On/Off, ONZOFF, PID, knee extension controller, PD plus gravity compensation), each a plain-Python class with a thin node.</description>
  <maintainer email="maintainers@fes-ros.org">FES ROS maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>fes_common</exec_depend>
  <exec_depend>fes_msgs</exec_depend>
  <exec_depend>fes_plant_sim</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>rosgraph_msgs</test_depend>
  <test_depend>fes_sensors</test_depend>
  <test_depend>fes_stimulator</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
