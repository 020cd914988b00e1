# diagnostic_aggregator (ros-jazzy-diagnostic-aggregator, a full ROS 2 install): the graph's
# /diagnostics grouped by subsystem on /diagnostics_agg, for rqt_robot_monitor or Foxglove.
#   ros2 run diagnostic_aggregator aggregator_node --ros-args --params-file \
#     $(ros2 pkg prefix fes_bringup)/share/fes_bringup/config/bringup/diagnostic_aggregator.yaml
# Status names are matched by the node that publishes them ("<node>: ..." or the node's name),
# so the groups hold under a namespace too.
analyzers:
  ros__parameters:
    path: FES
    stimulator:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Stimulator
      contains: ['stimulator']
      timeout: 5.0
    sensors:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Sensors
      contains: ['goniometer', 'insole', 'gyro', 'handle']
      timeout: 5.0
    control:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Control
      contains: ['supervisor', 'controller']
      timeout: 5.0
    recording:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Recording
      contains: ['recorder']
      timeout: 5.0
    simulation:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Simulation
      contains: ['plant']
      timeout: 5.0
    live_view:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Live view
      contains: ['live_view']
      timeout: 5.0
