<nodes>
    <node id="a" x="-477.465" y="0.000"/>
    <node id="b" x="477.465" y="0.000"/>
</nodes>
