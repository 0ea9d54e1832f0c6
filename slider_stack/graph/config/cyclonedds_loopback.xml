<?xml version="1.0" encoding="UTF-8"?>
<!-- slider-stack default: every node on this machine, over the loopback interface, no multicast.
     Discovery is unicast: each participant takes a participant index (its port pair) and sends its announcements
     to the ports of the indices 0..MaxAutoParticipantIndex on 127.0.0.1, so it works where multicast is blocked
     (containers, CI, laptops on guest Wi-Fi). Across machines use SLIDER_DDS=network (Cyclone's own defaults:
     plain multicast DDS discovery, as ROS 2 uses) or point CYCLONEDDS_URI at your own file. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <!-- 60 keeps a domain's ports below the next domain's (ports 7400 + 250 * domain + 10 + 2 * index). -->
      <MaxAutoParticipantIndex>60</MaxAutoParticipantIndex>
      <Peers>
        <Peer Address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
