<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for the camera images on one host (FASTRTPS_DEFAULT_PROFILES_FILE).

  A 640x400 rgb8 image is 768 kB; at 100 frames/s the default shared-memory segment of a
  receiving participant (512 kB) overflows, fragments are lost and reliable topics of that
  participant (joint states, commands) wait for the next heartbeat: seconds of delay, and
  lockstep timeouts. A 16 MB segment (and 4 MB UDP buffers as fallback) removes that.
  Every process that subscribes to images needs it, set before rclpy.init.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_large</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <maxMessageSize>4194304</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_large</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <!--
    Reliable writers announce what they sent every 50 ms (heartbeat; Fast DDS's default is 3 s):
    a sample a reader missed (a full segment, a descheduled process) is repaired within that,
    including the last samples before a node exits (each node lingers LINGER s,
    vtrack_ros/nodes/runtime.py): a demo stopped by Ctrl-C lost the bridge's last period in
    the bag while the controller had answered it.
  -->
  <data_writer profile_name="vtrack_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
  <participant profile_name="vtrack_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_large</transport_id>
        <transport_id>udp_large</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
