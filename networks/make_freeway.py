"""Write and build the periodic multi-lane test bed ``freeway{lanes}_n{drivers}`` (``sumo_freeway``).

The test bed is a closed loop, not a road: two edges, ``ab`` (the upper
semicircle, node ``a`` at (-R, 0) to node ``b`` at (R, 0)) and ``ba`` (the lower
one back), meeting tangentially so that netconvert keeps the junction lanes at
full speed. Both edges carry the same lanes with the same per-lane speed limits,
so lane ``i`` of ``ab`` continues as lane ``i`` of ``ba``. SUMO does not slow
vehicles for curvature on normal edges, so the loop is in effect a periodic
straight road of one lap per lane.

Unlike ``make_rings.py`` the lane speed limits never decrease from the rightmost
lane (index 0) to the leftmost, as on real multi-lane roads, and the edge shape
is the *centre line* of the carriageway (``spreadType="center"``) on a circle of
radius ``R = lap / (2 pi)``: the middle of the road draws exactly one lap, and
lane ``i`` draws ``2 pi (R + offset_i)``, where ``offset_i`` is its lateral
distance from the centre line (``check_geometry`` reports the largest relative
difference; it is ``pi * (lanes - 1) * 3.2 / lap`` and falls with the lap).

Each edge's ``length`` is set explicitly so that one lap of every lane (both
edges plus the two junction lanes, whose length netconvert decides) is exactly
``metres_per_driver * drivers``: all lanes then have the same length and the same
density scale. The length of the junction lanes is read from a first build and
the net is rebuilt once with the corrected edge length.

Run ``python networks/make_freeway.py`` to write and build the shipped design
(``DESIGN`` below, chosen by ``benchmarks/freeway_design.py``; see
``docs/sumo-freeway-design.md``) at ``DRIVER_COUNTS`` drivers. ``netconvert`` is
taken from the running interpreter's ``bin`` folder (where the ``eclipse-sumo``
wheel puts it), else from ``sumolib.checkBinary``.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: The shipped design: lane speed limits (m/s, rightmost lane first) and metres of
#: lane per driver. Chosen by measurement in docs/sumo-freeway-design.md.
DESIGN = {
    "lane_speeds": (12.0, 30.0, 30.0),
    "metres_per_driver": 10.0,
    # the measured selfish equilibrium and best allocation at 50 drivers (for checks)
    "check_allocations": {"equilibrium": (2, 24, 24), "best": (22, 14, 14)},
}
#: Driver counts of the shipped networks.
DRIVER_COUNTS = (50, 500)
#: Points per semicircle of the drawn shape.
POINTS = 60
#: SUMO's default lane width, m.
LANE_WIDTH = 3.2


def find_netconvert() -> str:
    """The ``netconvert`` next to ``sys.executable`` if it exists, else sumolib's."""
    beside = Path(sys.executable).parent / "netconvert"
    if beside.exists():
        return str(beside)
    import sumolib

    return sumolib.checkBinary("netconvert")


def check_monotone(lane_speeds: tuple[float, ...]) -> None:
    """Raise ``ValueError`` unless the limits never decrease from lane 0 leftwards."""
    if any(b < a for a, b in zip(lane_speeds, lane_speeds[1:])):
        raise ValueError(f"lane speeds must not decrease from right (index 0) to left: {lane_speeds}")


def freeway_name(lane_speeds: tuple[float, ...], drivers: int) -> str:
    """``freeway{lanes}_n{drivers}``, e.g. ``freeway3_n50``."""
    return f"freeway{len(lane_speeds)}_n{drivers}"


def freeway_sources(lane_speeds: tuple[float, ...], lap: float, junction_lane: float = 0.0) -> tuple[str, str]:
    """The ``.nod.xml`` and ``.edg.xml`` text of a loop of ``lap`` metres per lane.

    Args:
        lane_speeds: Speed limit of each lane, m/s, index 0 (rightmost) first.
        lap: Length of one lap of every lane, m.
        junction_lane: Length netconvert gives each of the two junction lanes
            (0 for a first build, which is then measured).
    """
    check_monotone(lane_speeds)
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
    edge_length = lap / 2 - junction_lane
    lanes = "".join(f'\n        <lane index="{i}" speed="{v:g}"/>' for i, v in enumerate(lane_speeds))
    edges = ["<edges>"]
    for edge, (frm, to), (start, stop) in (("ab", ("a", "b"), (math.pi, 0.0)), ("ba", ("b", "a"), (0.0, -math.pi))):
        edges.append(
            f'    <edge id="{edge}" from="{frm}" to="{to}" numLanes="{len(lane_speeds)}" '
            f'speed="{max(lane_speeds):g}" length="{edge_length:.3f}" spreadType="center"\n'
            f'          shape="{arc(start, stop)}">'
            f"{lanes}\n    </edge>"
        )
    edges.append("</edges>\n")
    return nodes, "\n".join(edges)


def _netconvert(stem: str, folder: Path, netconvert: str) -> Path:
    out = folder / f"{stem}.net.xml"
    cmd = [
        netconvert,
        "--node-files", f"{stem}.nod.xml",
        "--edge-files", f"{stem}.edg.xml",
        "--output-file", out.name,
        "--no-turnarounds", "true",
        "--junctions.corner-detail", "0",
    ]  # fmt: skip
    # Relative paths keep absolute paths out of the header netconvert writes.
    subprocess.run(cmd, check=True, cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return out


def lap_lengths(net_file: Path) -> dict[int, float]:
    """Declared length of one lap of each lane (edges plus junction lanes), from sumolib."""
    import sumolib

    net = sumolib.net.readNet(str(net_file), withInternal=True)
    laps: dict[int, float] = {}
    for edge in net.getEdges(withInternal=True):
        for lane in edge.getLanes():
            laps[lane.getIndex()] = laps.get(lane.getIndex(), 0.0) + lane.getLength()
    return laps


def check_geometry(net_file: Path) -> dict[str, float]:
    """Compare each lane's drawn shape with its declared length (sumolib).

    Returns ``{"declared_lap": ..., "max_rel_diff": ..., "min_lap_drawn": ...,
    "max_lap_drawn": ..., "junction_lane": ...}``: the declared lap (the same on
    every lane), and the largest relative difference between a lane's drawn lap
    (the polyline length of its shapes on both edges and the junction lanes) and
    the declared lap.
    """
    import sumolib

    net = sumolib.net.readNet(str(net_file), withInternal=True)
    declared: dict[int, float] = {}
    drawn: dict[int, float] = {}
    junction = 0.0
    for edge in net.getEdges(withInternal=True):
        for lane in edge.getLanes():
            i = lane.getIndex()
            shape = lane.getShape()
            length = sum(math.dist(p, q) for p, q in zip(shape, shape[1:]))
            declared[i] = declared.get(i, 0.0) + lane.getLength()
            drawn[i] = drawn.get(i, 0.0) + length
            if edge.getFunction() == "internal":
                junction = max(junction, lane.getLength())
    lap = max(declared.values())
    rel = max(abs(drawn[i] / declared[i] - 1.0) for i in declared)
    return {
        "declared_lap": lap,
        "declared_spread": max(declared.values()) - min(declared.values()),
        "max_rel_diff": rel,
        "min_lap_drawn": min(drawn.values()),
        "max_lap_drawn": max(drawn.values()),
        "junction_lane": junction,
    }


def build_freeway(
    lane_speeds: tuple[float, ...], drivers: int, metres_per_driver: float, folder: Path = HERE,
    name: str | None = None, netconvert: str | None = None,
) -> Path:
    """Write the sources and build ``NAME.net.xml`` in ``folder``; returns the net path.

    The edges' declared length is corrected once for the junction lanes, so that a
    lap of every lane is ``drivers * metres_per_driver`` metres.
    """
    netconvert = netconvert or find_netconvert()
    name = name or freeway_name(lane_speeds, drivers)
    lap = drivers * metres_per_driver
    junction = 0.0
    for _ in range(2):
        nodes, edges = freeway_sources(tuple(lane_speeds), lap, junction)
        (folder / f"{name}.nod.xml").write_text(nodes, encoding="utf-8")
        (folder / f"{name}.edg.xml").write_text(edges, encoding="utf-8")
        net = _netconvert(name, folder, netconvert)
        laps = lap_lengths(net)
        junction += (max(laps.values()) - lap) / 2
    return net


def main(argv: list[str] | None = None) -> int:
    """Write and build the shipped design (or one given on the command line)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", type=str, default=",".join(f"{v:g}" for v in DESIGN["lane_speeds"]),
                        help="lane speed limits in m/s, rightmost lane first, comma separated")
    parser.add_argument("--metres-per-driver", type=float, default=DESIGN["metres_per_driver"])
    parser.add_argument("--drivers", type=int, nargs="+", default=list(DRIVER_COUNTS))
    parser.add_argument("--out", type=Path, default=HERE)
    args = parser.parse_args(argv)
    speeds = tuple(float(s) for s in args.speeds.split(","))
    for n in args.drivers:
        net = build_freeway(speeds, n, args.metres_per_driver, args.out)
        geo = check_geometry(net)
        print(
            f"wrote {net.name} (+ .nod.xml, .edg.xml): {len(speeds)} lanes {speeds} m/s, "
            f"lap {geo['declared_lap']:.2f} m declared on every lane (spread {geo['declared_spread']:.3f} m), "
            f"drawn {geo['min_lap_drawn']:.1f} ... {geo['max_lap_drawn']:.1f} m "
            f"(max |drawn/declared - 1| = {100 * geo['max_rel_diff']:.2f} %), junction lanes {geo['junction_lane']:.2f} m"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
