<?xml version="1.0" encoding="UTF-8"?>
<!--
  fjm's Fast DDS profile (docs/hardware.md, section 6) over Fast DDS's own transports. fjm run
  applies it with transport shm (its default, udp, applies fastdds_udp_loopback.xml); for ros2 run
  or ros2 launch export
    FASTDDS_DEFAULT_PROFILES_FILE=<share>/fjm_control/config/fastdds.xml
  It changes two timings of Fast DDS's defaults and no transport:
  * discovery: a participant announces itself 10 times 0.1 s apart after it starts (default 5),
    then every 0.5 s (default 3 s). Nodes started together on two busy cores otherwise miss each
    other's first burst and match up to 3 s later (measured: 2.3 s of a 5-node run's start).
  * reliable writers send a heartbeat every 0.1 s (default 3 s): a sample a reader dropped is
    sent again within 0.1 s, and a writer waiting at exit for its readers' acknowledgements
    gets them within 0.1 s (measured: 1.3-2.0 s with the default).
  fastdds_udp_loopback.xml carries the same two settings (test/tools/test_fastdds_profiles.py).
  Element names: Fast DDS XML profiles, "DiscoveryConfig" and "DataWriter profiles".
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="fjm" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>10</count>
              <period><sec>0</sec><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <data_writer profile_name="fjm_writer" is_default_profile="true">
      <times>
        <heartbeat_period><sec>0</sec><nanosec>100000000</nanosec></heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
