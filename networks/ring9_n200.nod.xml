<nodes>
    <node id="a" x="-318.310" y="0.000"/>
    <node id="b" x="318.310" y="0.000"/>
</nodes>
