<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS discovery profile of the graphs pifdi starts itself (pifdi-orchestrator,
     pifdi-replay through the graph), set through FASTRTPS_DEFAULT_PROFILES_FILE unless one is
     set already (pifdi_sim.graph.dds). Fast DDS's defaults announce a participant 5 times at
     0.1 s, then every 3 s: a node that missed another's burst (it started later, or was busy
     importing) waits up to 3 s to discover it, and the graph's start waits with it. Here a
     participant announces 10 times at 0.05 s, then every 0.25 s (a few small packets per
     second on the loopback). Nothing else of Fast DDS's defaults changes. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="pifdi_graph_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
          <initialAnnouncements><count>10</count><period><sec>0</sec><nanosec>50000000</nanosec></period></initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
