cmake_minimum_required(VERSION 3.8)
project(fes_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AcquisitionFrame.msg"
  "msg/FootForce.msg"
  "msg/Insoles.msg"
  "msg/Phase.msg"
  "msg/SensorHealth.msg"
  "msg/SignalHealth.msg"
  "msg/StimulationCommand.msg"
  "msg/StimulationPulses.msg"
  "msg/StimulatorState.msg"
  "srv/RequestTransition.srv"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)

if(BUILD_TESTING)
  # Serialization, contract constants and a two-process DDS test of every type.
  find_package(ament_cmake_pytest REQUIRED)
  ament_add_pytest_test(test_interfaces test TIMEOUT 120)
endif()

ament_package()
