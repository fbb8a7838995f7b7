<?xml version="1.0" encoding="UTF-8"?>
<!--
  kinestream's Fast DDS profile: the ROS graph on this host only.

  Installed by kinestream.nodes.network (FASTDDS_DEFAULT_PROFILES_FILE) for the
  default discovery range, LOCALHOST: every participant talks over shared memory
  and over UDP on the loopback interface only, so that each of its sockets is
  bound to 127.0.0.1 and no other host can discover the graph or send into it.
  Discovery is unicast to 127.0.0.1 (no multicast), trying the ports of up to 32
  participants on this host. Data between processes goes over shared memory.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>kinestream_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>kinestream_loopback</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaces>
          <allowlist>
            <interface name="127.0.0.1"/>
          </allowlist>
        </interfaces>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="kinestream_localhost" is_default_profile="true">
      <rtps>
        <builtin>
          <!-- a unicast discovery locator: no multicast one is created -->
          <metatrafficUnicastLocatorList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
        </builtin>
        <userTransports>
          <transport_id>kinestream_shm</transport_id>
          <transport_id>kinestream_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
