<?xml version="1.0" encoding="UTF-8"?>
<!-- highway9: 9 lanes, lane j = road j of the default road set.
     Road weights by lane index: [1, 5, 10, 1, 5, 10, 1, 5, 10];
     lane speed limit = 10 + 2 * weight m/s (see README.md). -->
<edges>
    <edge id="highway" from="start" to="end" priority="1" numLanes="9" speed="30.0">
        <lane index="0" speed="12.0"/>
        <lane index="1" speed="20.0"/>
        <lane index="2" speed="30.0"/>
        <lane index="3" speed="12.0"/>
        <lane index="4" speed="20.0"/>
        <lane index="5" speed="30.0"/>
        <lane index="6" speed="12.0"/>
        <lane index="7" speed="20.0"/>
        <lane index="8" speed="30.0"/>
    </edge>
</edges>
