<nodes>
    <node id="a" x="-636.620" y="0.000"/>
    <node id="b" x="636.620" y="0.000"/>
</nodes>
