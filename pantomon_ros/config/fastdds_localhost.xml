<?xml version="1.0" encoding="UTF-8" ?>
<!-- pantomon's rig on one host: Fast DDS on this host only (shared memory, and UDP on the loopback interface for
     what cannot go through shared memory), with a shared-memory segment and port queue large enough that a burst
     of accelerometer samples is not dropped when a receiving process is briefly descheduled on a busy machine. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>pantomon_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <port_queue_capacity>8192</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>pantomon_udp_localhost</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="pantomon_rig" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>pantomon_shm</transport_id>
        <transport_id>pantomon_udp_localhost</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
