<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fes_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the FES graph: the graph description, launch files, the simulated session (main job) and its report, soak, timing, the benchmark registry, live view and experiment runner.</description>
  <maintainer email="maintainers@fes-ros.org">FES ROS maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>fes_common</exec_depend>
  <exec_depend>fes_msgs</exec_depend>
  <exec_depend>fes_control</exec_depend>
  <exec_depend>fes_plant_sim</exec_depend>
  <exec_depend>fes_sensors</exec_depend>
  <exec_depend>fes_stimulator</exec_depend>
  <exec_depend>fes_recording</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- Not packaged for Debian or Ubuntu, so no rosdep keys: the sweeps and the tuning command
       need ray and optuna, the live view foxglove-sdk; pip install them (requirements.in). -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-mypy</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-websockets</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
