<?xml version="1.0" encoding="UTF-8" ?>
<!-- pantomon's rig across hosts: Fast DDS's shared memory between the processes of one host, with a segment and port
     queue large enough that a burst of accelerometer samples is not dropped when a receiving process is briefly
     descheduled, and UDP on every interface to the other hosts (the shaker driver, the sensors' computer). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>pantomon_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <port_queue_capacity>8192</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>pantomon_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="pantomon_rig" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>pantomon_shm</transport_id>
        <transport_id>pantomon_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
