<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for mapval on one machine: a 16 MiB shared-memory segment instead of the
  default 512 KiB, so 2048x1024 label images (2 MiB mono8, 6 MiB rgb8 overlays) pass between
  processes through shared memory without overflowing the segment (an overflow drops the sample
  and reliable QoS repairs it only on the next heartbeat, hundreds of milliseconds later).
  UDP on the loopback interface stays for discovery and as the fallback.
  mapval node, mapval replay and mapval demo use it unless FASTRTPS_DEFAULT_PROFILES_FILE is set.
  For your own publishers of images: export FASTRTPS_DEFAULT_PROFILES_FILE=$(python -c "from mapval_ros.resources import config_path; print(config_path('fastdds_localhost.xml'))")
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>mapval_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>mapval_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="mapval_localhost" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>mapval_shm</transport_id>
        <transport_id>mapval_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
