<?xml version="1.0" encoding="UTF-8"?>
<!--
  Cyclone DDS 0.10 configuration for everything on one host (tests, the direct quickstart, and
  docker compose with network_mode: host).  Use it with
    export CYCLONEDDS_URI=file:///path/to/deploy/cyclonedds-loopback.xml
  - Only the loopback interface: nothing leaves the machine.  `lo` has no multicast flag, so
    multicast is off and discovery is unicast to the peer 127.0.0.1.
  - Unicast discovery probes one port per participant index; the default of 9 indices limits a
    host to 9 participants, so MaxAutoParticipantIndex is raised to 100.
  - Loopback carries datagrams up to 64 KiB: messages of up to 65500 bytes in fragments of
    62000 (Cyclone's defaults, 14720 and 1344, suit a 1500-byte Ethernet MTU), so that a
    40 MB batch is about 700 datagrams instead of 30,000 (a million-sample batch reaches the
    daemon in about 0.4 s instead of 0.9, and the daemon's peak memory drops by a third).
  - A shorter lease (3 s instead of 10 s) lets survivors notice a peer killed with -9 sooner;
    keep it well above scheduling hiccups of a loaded machine.
  Domain id="any": the domain id is chosen by each participant (tests pick their own so that
  parallel runs do not meet).
-->
<CycloneDDS xmlns="https://cdds.io/config"
            xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
            xsi:schemaLocation="https://cdds.io/config https://raw.githubusercontent.com/eclipse-cyclonedds/cyclonedds/releases/0.10.x/etc/cyclonedds.xsd">
  <Domain id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="lo"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
      <MaxMessageSize>65500B</MaxMessageSize>
      <FragmentSize>62000B</FragmentSize>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>100</MaxAutoParticipantIndex>
      <Peers>
        <Peer address="127.0.0.1"/>
      </Peers>
      <LeaseDuration>3s</LeaseDuration>
    </Discovery>
  </Domain>
</CycloneDDS>
