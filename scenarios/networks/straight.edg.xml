<?xml version="1.0" encoding="UTF-8"?>
<!-- Two lanes from A to B, 100 km/h. -->
<edges>
  <edge id="AB" from="A" to="B" numLanes="2" speed="27.78"/>
</edges>
