<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS (2.x) participant discovery for the harness's runs (aps_bringup.harness.ros_env).
     Fast DDS announces a new participant 5 times, 100 ms apart, then every 3 s: a process
     that starts while the others are still creating theirs (six at once on two cores) often
     misses those first announcements and finds its peers only 3 s later. Announcing 20 times,
     50 ms apart, then every 250 ms lets the graph connect as soon as its processes are up
     (the lease duration, 20 s, is unchanged). -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="aps_discovery" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>20</count>
              <period><nanosec>50000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><nanosec>250000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
