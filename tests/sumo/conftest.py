"""Shared fixtures of the SUMO backend tests (real libsumo, no mocks).

libsumo holds one simulation per process, so every test opens its
:class:`~quicr_traffic.sumo.SumoHighway` in a ``with`` block and never two at once.
"""

from __future__ import annotations

from pathlib import Path

import pytest

NETWORKS = Path(__file__).resolve().parents[2] / "networks"


@pytest.fixture
def highway3() -> Path:
    """The 3-lane, 3 km test network."""
    return NETWORKS / "highway3.net.xml"


@pytest.fixture
def highway9() -> Path:
    """The 9-lane, 8 km network of the default road set."""
    return NETWORKS / "highway9.net.xml"


def build_network(folder: Path, name: str, nodes: str, edges: str, *options: str, connections: str = "") -> Path:
    """Write ``NAME.nod.xml``/``NAME.edg.xml`` in ``folder`` and build ``NAME.net.xml`` with netconvert.

    Args:
        nodes: The ``<node .../>`` elements.
        edges: The ``<edge ...>`` elements.
        options: Extra netconvert options.
        connections: ``<connection .../>`` elements that replace netconvert's own guesses.
    """
    import subprocess

    from quicr_traffic.sumo._deps import sumo_binary

    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.nod.xml").write_text(f"<nodes>{nodes}</nodes>\n")
    (folder / f"{name}.edg.xml").write_text(f"<edges>{edges}</edges>\n")
    if connections:
        (folder / f"{name}.con.xml").write_text(f"<connections>{connections}</connections>\n")
        options = (*options, "-x", f"{name}.con.xml")
    subprocess.run(
        [sumo_binary("netconvert"), "-n", f"{name}.nod.xml", "-e", f"{name}.edg.xml", "-o", f"{name}.net.xml",
         "--no-turnarounds", "true", *options],
        cwd=folder, check=True, capture_output=True,
    )
    return folder / f"{name}.net.xml"


def lanes_xml(speeds: list[float], allow: dict[int, str] | None = None) -> str:
    """``<lane>`` children with the given speed limits (and ``allow`` classes by index)."""
    allow = allow or {}
    return "".join(
        f'<lane index="{j}" speed="{v}"' + (f' allow="{allow[j]}"' if j in allow else "") + "/>"
        for j, v in enumerate(speeds)
    )


def straight_route(folder: Path, name: str = "stretch", *, lengths=(400.0, 300.0, 500.0), lanes=4,
                   speeds=None, allow=None, connections: str = "") -> Path:
    """A straight highway of ``len(lengths)`` consecutive edges ``e0, e1, ...`` with ``lanes`` lanes each."""
    speeds = speeds or [12.0, 20.0, 30.0, 30.0][:lanes] + [30.0] * max(0, lanes - 4)
    xs = [0.0]
    for length in lengths:
        xs.append(xs[-1] + length)
    nodes = "".join(f'<node id="n{i}" x="{x}" y="0"/>' for i, x in enumerate(xs))
    edges = "".join(
        f'<edge id="e{i}" from="n{i}" to="n{i + 1}" numLanes="{lanes}" speed="30">'
        f"{lanes_xml(speeds, allow if i == 0 else None)}</edge>"
        for i in range(len(lengths))
    )
    return build_network(folder, name, nodes, edges, connections=connections)


def ring_network(folder: Path, name: str = "ring", *, length: float = 600.0, lanes: int = 3, points: int = 24,
                 speeds: list[float] | None = None) -> Path:
    """A closed ring of two semicircle edges ``ab`` (upper) and ``ba`` (lower), ``length`` m per lane."""
    import math

    radius = length / (2 * math.pi)

    def arc(a0: float, a1: float) -> str:
        return " ".join(
            f"{radius * math.cos(a0 + (a1 - a0) * i / points):.3f},{radius * math.sin(a0 + (a1 - a0) * i / points):.3f}"
            for i in range(points + 1)
        )

    speeds = speeds or ([12.0, 20.0, 30.0] * lanes)[:lanes]
    nodes = f'<node id="a" x="{-radius:.3f}" y="0"/><node id="b" x="{radius:.3f}" y="0"/>'
    edges = (
        f'<edge id="ab" from="a" to="b" numLanes="{lanes}" speed="30" shape="{arc(math.pi, 0.0)}">'
        f"{lanes_xml(speeds)}</edge>"
        f'<edge id="ba" from="b" to="a" numLanes="{lanes}" speed="30" shape="{arc(0.0, -math.pi)}">'
        f"{lanes_xml(speeds)}</edge>"
    )
    return build_network(folder, name, nodes, edges, "--junctions.corner-detail", "0")


@pytest.fixture
def nets():
    """The network builders above: ``nets.build``, ``nets.straight``, ``nets.ring``."""
    from types import SimpleNamespace

    return SimpleNamespace(build=build_network, straight=straight_route, ring=ring_network)
