<?xml version="1.0" encoding="UTF-8" ?>
<!-- pantomon's rig on one host: Fast DDS on this host only (shared memory, and UDP on the loopback interface for
     what cannot go through shared memory), with a shared-memory segment and port queue large enough that a burst
     of accelerometer samples is not dropped when a receiving process is briefly descheduled on a busy machine; and
     writers that keep a sample sent "under way" to a reliable reader for 5 ms before a NACK of it is answered
     (Fast DDS's default of 0 wakes the writer's event thread, and contends for the writer's lock, once per sample
     and reader: a fifth of the simulated plant's CPU at 1 kHz). A sample lost on the way is still sent again, at
     most 5 ms later than it would have been. -->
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
  <data_writer profile_name="pantomon_writer" is_default_profile="true">
    <times>
      <nackSupressionDuration><sec>0</sec><nanosec>5000000</nanosec></nackSupressionDuration>
    </times>
  </data_writer>
</profiles>
