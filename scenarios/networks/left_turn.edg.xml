<?xml version="1.0" encoding="UTF-8"?>
<!-- One lane each way but E-C, which has a through lane and a left-turn lane; 50 km/h; the
     major road (W-E) has priority 2, the minor (S-N) 1. -->
<edges>
  <edge id="WC" from="W" to="C" numLanes="1" speed="13.89" priority="2"/>
  <edge id="CE" from="C" to="E" numLanes="1" speed="13.89" priority="2"/>
  <edge id="EC" from="E" to="C" numLanes="2" speed="13.89" priority="2"/>
  <edge id="CW" from="C" to="W" numLanes="1" speed="13.89" priority="2"/>
  <edge id="SC" from="S" to="C" numLanes="1" speed="13.89" priority="1"/>
  <edge id="CN" from="C" to="N" numLanes="1" speed="13.89" priority="1"/>
  <edge id="NC" from="N" to="C" numLanes="1" speed="13.89" priority="1"/>
  <edge id="CS" from="C" to="S" numLanes="1" speed="13.89" priority="1"/>
</edges>
