<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fes_recording</name>
  <version>0.1.0</version>
  <description>Session recording to MCAP as rosbag2 writes it, the bag player, bag reading and recovery, and replay of recorded sessions through any controller.</description>
  <maintainer email="maintainers@fes-ros.org">FES ROS maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>fes_common</exec_depend>
  <exec_depend>fes_msgs</exec_depend>
  <exec_depend>fes_control</exec_depend>
  <exec_depend>fes_plant_sim</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>std_msgs</test_depend>
  <test_depend>fes_sensors</test_depend>
  <test_depend>fes_stimulator</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
