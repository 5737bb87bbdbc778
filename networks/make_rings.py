"""Write the plain-XML sources of the congestible ring networks ``ring9_n{N}``.

A ring is two edges, ``ab`` (the upper semicircle, node ``a`` at (-R, 0) to node
``b`` at (R, 0)) and ``ba`` (the lower one back), meeting tangentially so that
netconvert keeps the junction lanes at full speed (with straight edges meeting at
an angle it cuts the turning speed to about 4 m/s). Both edges carry the same
nine lanes with the highway's speed limits 12, 20, 30, 12, ... m/s (the weight
map of README.md), so lane ``i`` of ``ab`` continues as lane ``i`` of ``ba``.

The ring length scales with the driver count, as the abstract model's capacities
do: ``METRES_PER_DRIVER`` metres of lane per driver. Every lane then has the same
density scale, and the most crowded lane a learner can produce (all ``N`` drivers
on one lane, 100 vehicles per km) still fits: SUMO's default car needs 7.5 m
(5 m long, 2.5 m minimum gap). Each edge's ``length`` is set explicitly so that
one lap of a lane (both edges plus the two ~1.1 m junction lanes) is ``N * 10`` m;
the drawn shape is only geometry.

Run ``python networks/make_rings.py`` and then ``python networks/build.py``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: Driver counts of the shipped ring scenarios (sumo_ring*, 40 ... 500 drivers).
DRIVER_COUNTS = (40, 50, 100, 200, 300, 400, 500)
#: Metres of ring (per lane) per driver.
METRES_PER_DRIVER = 10.0
#: Lane speed limits by lane index, m/s (10 + 2 w for the weights 1, 5, 10).
LANE_SPEEDS = (12, 20, 30, 12, 20, 30, 12, 20, 30)
#: Length netconvert gives each of the two junction lanes (measured on the built nets).
JUNCTION_LANE = 1.13
#: Points per semicircle of the drawn shape.
POINTS = 40


def ring_sources(drivers: int) -> tuple[str, str]:
    """The ``.nod.xml`` and ``.edg.xml`` text of the ring for ``drivers`` drivers."""
    lap = METRES_PER_DRIVER * drivers
    radius = lap / (2 * math.pi)

    def arc(start: float, stop: float) -> str:
        angles = (start + (stop - start) * i / POINTS for i in range(POINTS + 1))
        return " ".join(f"{radius * math.cos(a):.3f},{radius * math.sin(a):.3f}" for a in angles)

    nodes = (
        "<nodes>\n"
        f'    <node id="a" x="{-radius:.3f}" y="0.000"/>\n'
        f'    <node id="b" x="{radius:.3f}" y="0.000"/>\n'
        "</nodes>\n"
    )
    edge_length = lap / 2 - JUNCTION_LANE
    lanes = "".join(f'\n        <lane index="{i}" speed="{v}"/>' for i, v in enumerate(LANE_SPEEDS))
    edges = ["<edges>"]
    for edge, (frm, to), (start, stop) in (("ab", ("a", "b"), (math.pi, 0.0)), ("ba", ("b", "a"), (0.0, -math.pi))):
        edges.append(
            f'    <edge id="{edge}" from="{frm}" to="{to}" numLanes="{len(LANE_SPEEDS)}" '
            f'speed="{max(LANE_SPEEDS)}" length="{edge_length:.2f}"\n          shape="{arc(start, stop)}">'
            f"{lanes}\n    </edge>"
        )
    edges.append("</edges>\n")
    return nodes, "\n".join(edges)


def main() -> int:
    """Write the sources of every ring in ``DRIVER_COUNTS``."""
    for n in DRIVER_COUNTS:
        nodes, edges = ring_sources(n)
        (HERE / f"ring9_n{n}.nod.xml").write_text(nodes, encoding="utf-8")
        (HERE / f"ring9_n{n}.edg.xml").write_text(edges, encoding="utf-8")
        print(f"wrote networks/ring9_n{n}.nod.xml, .edg.xml ({METRES_PER_DRIVER * n:.0f} m per lane)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
