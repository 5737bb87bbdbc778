<?xml version="1.0" encoding="UTF-8"?>
<!-- highway9: one straight 8 km edge, west to east. -->
<nodes>
    <node id="start" x="0.0" y="0.0" type="priority"/>
    <node id="end" x="8000.0" y="0.0" type="priority"/>
</nodes>
