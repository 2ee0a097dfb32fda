<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS participant profile for heeltoe's scripts, tests and benchmarks
  (set by heeltoe_ros/ros_environment.py through FASTRTPS_DEFAULT_PROFILES_FILE).

  * UDPv4 is allowed on 127.0.0.1 only: no datagram can leave loopback.
  * Shared memory carries the data between processes of one machine, in a 32 MB
    segment per participant: a GA generation's batch messages are several MB, and
    the default 512 kB segment makes a writer wait for readers to free it fragment
    by fragment (3.6 MB round trip: 17.8 ms by default, 7 ms with this segment).
    The segment is a sparse file in /dev/shm; containers need shm of a few hundred MB.
  * A participant that dies without saying goodbye (SIGKILL, a crash) is removed from the
    graph when its lease runs out: 5 s here instead of Fast DDS's 20 s, announced every
    second, so a client notices a dead server within seconds (issue 16).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>heeltoe_shared_memory</transport_id>
        <type>SHM</type>
        <segment_size>33554432</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>heeltoe_loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="heeltoe_loopback" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>5</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
        </builtin>
        <userTransports>
          <transport_id>heeltoe_shared_memory</transport_id>
          <transport_id>heeltoe_loopback_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
