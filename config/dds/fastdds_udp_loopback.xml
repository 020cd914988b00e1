<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile of the stack: user data over UDP on 127.0.0.1, not shared memory.

  Under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (the stack's default) rmw_fastrtps replaces the
  transports of any profile by its own shared-memory and UDPv4 transports. What a profile can
  still set is where a participant asks to receive user data: here one UDPv4 locator on
  127.0.0.1, so no participant announces a shared-memory locator and no writer sends through
  shared memory. A writer whose shared-memory reader was SIGKILLed blocks in publish() for 1-2 s
  (eProsima/Fast-DDS issues 5469, 6535); over UDP it does not (./fes bench dds_stall). The
  stack's default on a LOCALHOST graph: fes_common.ros_env points FASTRTPS_DEFAULT_PROFILES_FILE
  at the installed copy in every process it starts, unless the user chose a profile.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="fes_udp_loopback" is_default_profile="true">
      <rtps>
        <defaultUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </defaultUnicastLocatorList>
      </rtps>
    </participant>
  </profiles>
</dds>
