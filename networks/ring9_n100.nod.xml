<nodes>
    <node id="a" x="-159.155" y="0.000"/>
    <node id="b" x="159.155" y="0.000"/>
</nodes>
