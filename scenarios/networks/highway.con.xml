<?xml version="1.0" encoding="UTF-8"?>
<!-- The ramp feeds the acceleration lane (index 0); the main road keeps lanes 1..3. -->
<connections>
  <connection from="ramp" to="east_merge" fromLane="0" toLane="0"/>
  <connection from="east_1" to="east_merge" fromLane="0" toLane="1"/>
  <connection from="east_1" to="east_merge" fromLane="1" toLane="2"/>
  <connection from="east_1" to="east_merge" fromLane="2" toLane="3"/>
  <connection from="east_merge" to="east_2" fromLane="0" toLane="0"/>
  <connection from="east_merge" to="east_2" fromLane="1" toLane="0"/>
  <connection from="east_merge" to="east_2" fromLane="2" toLane="1"/>
  <connection from="east_merge" to="east_2" fromLane="3" toLane="2"/>
</connections>
