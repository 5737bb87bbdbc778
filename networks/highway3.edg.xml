<?xml version="1.0" encoding="UTF-8"?>
<!-- highway3: 3 lanes, road weights [1, 5, 10] by lane index;
     lane speed limit = 10 + 2 * weight m/s (see README.md). -->
<edges>
    <edge id="highway" from="start" to="end" priority="1" numLanes="3" speed="30.0">
        <lane index="0" speed="12.0"/>
        <lane index="1" speed="20.0"/>
        <lane index="2" speed="30.0"/>
    </edge>
</edges>
