<?xml version="1.0" encoding="UTF-8"?>
<!-- A straight 1 km road from A to B. -->
<nodes>
  <node id="A" x="0" y="0" type="priority"/>
  <node id="B" x="1000" y="0" type="priority"/>
</nodes>
