<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile that flipper_control's processes load unless the user set
  FASTRTPS_DEFAULT_PROFILES_FILE (nodes/common.py configure_dds; docs/deployment.md).

  leaseAnnouncement: how often a participant re-announces itself (Fast DDS default 3 s).
  A participant that joins learns of the running ones only from their next announcement,
  so `flipperctl stop` waited 2.5-3.0 s for a service it had already been told of; at
  0.5 s it waits at most 0.5 s (docs/benchmarks.md, "Service discovery"). leaseDuration
  stays Fast DDS's 20 s.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="flipper_control_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>500000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
