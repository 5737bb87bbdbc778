<?xml version="1.0" encoding="UTF-8"?>
<!-- highway3: one straight 3 km edge, west to east; small net for fast tests. -->
<nodes>
    <node id="start" x="0.0" y="0.0" type="priority"/>
    <node id="end" x="3000.0" y="0.0" type="priority"/>
</nodes>
