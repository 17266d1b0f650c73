<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults for the rig's processes (FASTRTPS_DEFAULT_PROFILES_FILE, set by the
  launcher and `rig node` unless the user set one). ROS QoS (history, reliability,
  durability) still comes from the nodes; this only shortens the reliable writers'
  heartbeat period from Fast DDS's 3 s to 50 ms, so a sample dropped by a busy receiver
  is resent within tens of milliseconds instead of seconds: in lockstep a 3 s resend
  stalls the whole loop and can outlast the watchdog.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="rig_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
