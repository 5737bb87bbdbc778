<nodes>
    <node id="a" x="-79.577" y="0.000"/>
    <node id="b" x="79.577" y="0.000"/>
</nodes>
