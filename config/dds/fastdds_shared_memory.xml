<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile that changes nothing: Fast DDS's own defaults, user data through
  shared memory between the processes of one machine. The stack uses fastdds_udp_loopback.xml on
  a loopback-only graph (fes_common.ros_env); the DDS benchmarks point every process here to
  measure the shared-memory default beside it.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="fes_shared_memory" is_default_profile="true">
      <rtps/>
    </participant>
  </profiles>
</dds>
