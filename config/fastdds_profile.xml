<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile that flipper_control's processes load unless the user set
  FASTRTPS_DEFAULT_PROFILES_FILE (nodes/common.py configure_dds; docs/deployment.md).

  leaseAnnouncement: how often a participant re-announces itself (Fast DDS default 3 s).
  A participant that joins learns of the running ones only from their next announcement,
  so `flipperctl stop` waited 2.5-3.0 s for a service it had already been told of; at
  0.5 s it waits at most 0.5 s (docs/benchmarks.md, "Service discovery").

  sendSocketBufferSize, listenSocketBufferSize: 1 MiB, not the system's 208 KiB default.
  With UDP alone, a burst (a bringup starting, a tool joining) overflowed receive buffers
  while the host was busy: /proc/net/snmp RcvbufErrors rose and discovery or a service
  reply waited for a resend. The kernel caps them at net.core.[rw]mem_max.

  leaseDuration: how long others keep a participant that went silent (Fast DDS default
  20 s). A killed process (SIGKILL, a dropped link) leaves its readers matched until then:
  gait_phase ends a Swim goal whose client is gone once its feedback reader is gone, so
  3 s (six announcements) bounds that, where 20 s let a robot swim on for 20 s.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="flipper_control_participant" is_default_profile="true">
    <rtps>
      <sendSocketBufferSize>1048576</sendSocketBufferSize>
      <listenSocketBufferSize>1048576</listenSocketBufferSize>
      <builtin>
        <discovery_config>
          <leaseDuration>
            <sec>3</sec>
            <nanosec>0</nanosec>
          </leaseDuration>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>500000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
