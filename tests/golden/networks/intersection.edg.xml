<?xml version="1.0" encoding="UTF-8"?>
<!-- Three lanes each way on every arm, 50 km/h. -->
<edges>
  <edge id="N_in" from="N" to="C" numLanes="3" speed="13.89"/>
  <edge id="N_out" from="C" to="N" numLanes="3" speed="13.89"/>
  <edge id="E_in" from="E" to="C" numLanes="3" speed="13.89"/>
  <edge id="E_out" from="C" to="E" numLanes="3" speed="13.89"/>
  <edge id="S_in" from="S" to="C" numLanes="3" speed="13.89"/>
  <edge id="S_out" from="C" to="S" numLanes="3" speed="13.89"/>
  <edge id="W_in" from="W" to="C" numLanes="3" speed="13.89"/>
  <edge id="W_out" from="C" to="W" numLanes="3" speed="13.89"/>
</edges>
