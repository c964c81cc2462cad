<?xml version="1.0" encoding="UTF-8"?>
<!-- 3 lanes each way at 120 km/h; the ramp (1 lane, 60 km/h) becomes a 250 m acceleration lane. -->
<edges>
  <edge id="east_1" from="W" to="merge" numLanes="3" speed="33.33"/>
  <edge id="east_merge" from="merge" to="merge_end" numLanes="4" speed="33.33"/>
  <edge id="east_2" from="merge_end" to="E" numLanes="3" speed="33.33"/>
  <edge id="ramp" from="ramp_start" to="merge" numLanes="1" speed="16.67"/>
  <edge id="west_1" from="Ew" to="Mw" numLanes="3" speed="33.33"/>
  <edge id="west_2" from="Mw" to="Ww" numLanes="3" speed="33.33"/>
</edges>
