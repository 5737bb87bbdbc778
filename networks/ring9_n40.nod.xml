<nodes>
    <node id="a" x="-63.662" y="0.000"/>
    <node id="b" x="63.662" y="0.000"/>
</nodes>
