<?xml version="1.0" encoding="UTF-8" ?>
<!--
  croprow multi-machine FastDDS profile: shared memory (8 MB segment) between local processes and
  UDP on every interface so that another machine (a laptop running `croprow topic echo`) can join.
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
        <transport_id>croprow_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="croprow_network" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>croprow_shm</transport_id>
          <transport_id>croprow_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
