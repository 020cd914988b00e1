<?xml version="1.0" encoding="UTF-8"?>
<!--
  SROS2 access control for the fes_ros graph (docs/contracts.md, "Command authority").
  Only the controller may publish stim/command, only the supervisor phase; the stimulator's
  e-stop, re-arm and lifecycle services are served by the stimulator only and called by the
  operator's enclave (and the supervisor, for the e-stop). Untested here (no DDS security plugin
  in the PyPI install). On a full ROS 2 Jazzy install:
    ros2 security create_keystore keys
    ros2 security create_permission keys /fes/<node> config/sros2/fes_graph_policy.xml
  for each enclave below, then run every node with ROS_SECURITY_KEYSTORE=keys,
  ROS_SECURITY_ENABLE=true, ROS_SECURITY_STRATEGY=Enforce and its enclave (the ROS argument
  -e /fes/<node>). Topic names are relative to the graph's namespace (none here).
-->
<policy version="0.2.0"
        xmlns:xi="http://www.w3.org/2001/XInclude">
  <enclaves>
    <enclave path="/fes/controller">
      <profiles>
        <profile ns="/" node="controller">
          <topics publish="ALLOW">
            <topic>stim/command</topic>
            <topic>rosout</topic>
            <topic>diagnostics</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>phase</topic>
            <topic>phase/per_sample</topic>
            <topic>stim/state</topic>
            <topic>joint_states</topic>
            <topic>insoles</topic>
            <topic>clock</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/fes/supervisor">
      <profiles>
        <profile ns="/" node="supervisor">
          <topics publish="ALLOW">
            <topic>phase</topic>
            <topic>phase/per_sample</topic>
            <topic>rosout</topic>
            <topic>diagnostics</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_states</topic>
            <topic>handles/left</topic>
            <topic>handles/right</topic>
            <topic>sensors/health</topic>
            <topic>stim/state</topic>
            <topic>clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>supervisor/request</service>
            <service>supervisor/emergency_stop</service>
          </services>
          <services request="ALLOW">
            <service>emergency_stop</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/fes/stimulator">
      <profiles>
        <profile ns="/" node="stimulator">
          <topics publish="ALLOW">
            <topic>stim/state</topic>
            <topic>diagnostics</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
            <topic>stimulator/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>stim/command</topic>
            <topic>phase</topic>
            <topic>clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>emergency_stop</service>
            <service>stimulator/rearm</service>
            <service>stimulator/change_state</service>
            <service>stimulator/get_state</service>
            <service>stimulator/get_available_states</service>
            <service>stimulator/get_available_transitions</service>
            <service>stimulator/get_transition_graph</service>
            <service>stimulator/get_parameters</service>
            <service>stimulator/list_parameters</service>
            <service>stimulator/describe_parameters</service>
            <service>stimulator/get_parameter_types</service>
          </services>
          <!-- No set_parameters for anyone: every safety parameter is read-only anyway. -->
        </profile>
      </profiles>
    </enclave>
    <enclave path="/fes/operator">
      <profiles>
        <profile ns="/" node="session_operator">
          <topics subscribe="ALLOW">
            <topic>phase</topic>
            <topic>stim/state</topic>
            <topic>diagnostics</topic>
            <topic>rosout</topic>
          </topics>
          <services request="ALLOW">
            <service>supervisor/request</service>
            <service>supervisor/emergency_stop</service>
            <service>emergency_stop</service>
            <service>stimulator/rearm</service>
            <service>stimulator/change_state</service>
            <service>stimulator/get_state</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
