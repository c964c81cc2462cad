<?xml version="1.0" encoding="UTF-8"?>
<!-- A 1.6 km two-way motorway running east, with an on-ramp joining the eastbound carriageway. -->
<nodes>
  <node id="W" x="0" y="0" type="priority"/>
  <node id="merge" x="600" y="0" type="priority"/>
  <node id="merge_end" x="850" y="0" type="priority"/>
  <node id="E" x="1600" y="0" type="priority"/>
  <node id="ramp_start" x="250" y="-160" type="priority"/>
  <!-- westbound carriageway, 12 m north of the eastbound one -->
  <node id="Ew" x="1600" y="12" type="priority"/>
  <node id="Mw" x="800" y="12" type="priority"/>
  <node id="Ww" x="0" y="12" type="priority"/>
</nodes>
