<nodes>
    <node id="a" x="-795.775" y="0.000"/>
    <node id="b" x="795.775" y="0.000"/>
</nodes>
