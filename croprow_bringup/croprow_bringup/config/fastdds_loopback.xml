<?xml version="1.0" encoding="UTF-8" ?>
<!--
  croprow default FastDDS profile: all traffic on this machine.
  UDP only on 127.0.0.1 plus shared memory with an 8 MB segment, so that best-effort 640x360 RGB
  images at 30 Hz arrive without loss (stock transports lost 75-88 % of such frames here).
  Multi-machine use (robot + laptop): `croprow launch ... --dds network` or set
  FASTRTPS_DEFAULT_PROFILES_FILE to fastdds_network.xml.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>croprow_shm</transport_id>
        <type>SHM</type>
        <segment_size>8388608</segment_size>
        <maxMessageSize>8388608</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>croprow_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="croprow_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>croprow_shm</transport_id>
          <transport_id>croprow_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
