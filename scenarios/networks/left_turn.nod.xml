<?xml version="1.0" encoding="UTF-8"?>
<!-- An unsignalised 4-way junction "C" with 250 m arms: W-E is the major road, S-N the minor. -->
<nodes>
  <node id="C" x="0" y="0" type="priority"/>
  <node id="N" x="0" y="250" type="priority"/>
  <node id="E" x="250" y="0" type="priority"/>
  <node id="S" x="0" y="-250" type="priority"/>
  <node id="W" x="-250" y="0" type="priority"/>
</nodes>
