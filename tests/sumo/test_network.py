"""Reading and checking routes before SUMO starts: real netconvert-built networks, real sumolib."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from quicr_traffic.errors import ConfigError
from quicr_traffic.sumo import read_route



def test_one_edge_highway_is_an_open_route(highway9: Path) -> None:
    route = read_route(highway9, ["highway"], roads=9)
    assert route.edge_ids == ("highway",) and route.lanes == 9 and not route.closed
    assert route.length == 8000.0 and route.offsets == (0.0,)
    assert route.junction_lanes == () and route.passenger_lanes == tuple(range(9))
    assert route.max_speed() == 30.0 and route.max_speed(1) == 12.0


def test_multi_edge_route_keeps_lanes_across_junctions(nets, tmp_path: Path) -> None:
    net = nets.straight(tmp_path, lengths=(400.0, 300.0, 500.0))
    route = read_route(net, ["e0", "e1", "e2"], roads=3)
    assert not route.closed and route.lanes == 4
    assert route.length == pytest.approx(1200.0, abs=1.0)
    assert route.offsets[1] == pytest.approx(400.0, abs=0.5) and route.offsets[2] == pytest.approx(700.0, abs=1.0)
    # One junction lane per lane and junction, each mapped to its own lane index.
    assert sorted(j for _, j in route.junction_lanes) == [0, 0, 1, 1, 2, 2, 3, 3]
    assert all(lane.startswith(":n") for lane, _ in route.junction_lanes)
    # A part of the stretch is a route too.
    assert read_route(net, ["e1", "e2"], roads=4).length == pytest.approx(800.0, abs=1.0)


def test_ring_is_a_closed_route(nets, tmp_path: Path) -> None:
    net = nets.ring(tmp_path, length=600.0)
    route = read_route(net, ["ab", "ba"], roads=3)
    assert route.closed and route.lanes == 3
    # netconvert draws the lanes beside the 600 m centre line and cuts the junctions out.
    assert route.length == sum(e.length for e in route.edges) and 540.0 < route.length < 600.0
    # Both junctions (b between ab and ba, a closing the loop) map lane j to road j.
    assert sorted(route.junction_lanes) == [(":a_0_0", 0), (":a_0_1", 1), (":a_0_2", 2),
                                            (":b_0_0", 0), (":b_0_1", 1), (":b_0_2", 2)]
    # Half of the ring is an open route.
    assert not read_route(net, ["ab"], roads=3).closed


def test_a_junction_that_shifts_lanes_is_refused(nets, tmp_path: Path) -> None:
    shift = "".join(f'<connection from="e0" to="e1" fromLane="{j}" toLane="{min(j + 1, 3)}"/>' for j in range(4))
    net = nets.straight(tmp_path, lengths=(300.0, 300.0), connections=shift)
    with pytest.raises(ConfigError, match=re.escape("route: lane 0 of edge 'e0' does not continue on lane 0 of the next edge 'e1' (it leads to lanes [1])")):
        read_route(net, ["e0", "e1"], roads=3)


def test_edges_with_different_lane_counts_are_refused(nets, tmp_path: Path) -> None:
    nodes = '<node id="a" x="0" y="0"/><node id="b" x="300" y="0"/><node id="c" x="600" y="0"/>'
    edges = '<edge id="e0" from="a" to="b" numLanes="4"/><edge id="e1" from="b" to="c" numLanes="3"/>'
    net = nets.build(tmp_path, "drop", nodes, edges)
    with pytest.raises(ConfigError, match="route: edge 'e1' has 3 lanes but 'e0' has 4"):
        read_route(net, ["e0", "e1"], roads=3)


def test_a_bus_lane_among_the_roads_is_refused_and_beyond_them_is_skipped(nets, tmp_path: Path) -> None:
    net = nets.straight(tmp_path, lengths=(500.0,), allow={0: "bus"})
    with pytest.raises(ConfigError, match="network: lane 'e0_0' .road 0. does not allow passenger cars"):
        read_route(net, ["e0"], roads=3)
    net = nets.straight(tmp_path / "left", lengths=(500.0,), allow={3: "bus"})
    route = read_route(net, ["e0"], roads=3)
    assert route.passenger_lanes == (0, 1, 2)


def test_missing_junction_and_duplicate_lane_ids_are_refused(nets, tmp_path: Path, highway3: Path) -> None:
    text = highway3.read_text()
    missing = tmp_path / "missing.net.xml"
    missing.write_text(re.sub(r'<junction id="end".*?</junction>|<junction id="end"[^>]*/>', "", text, flags=re.S))
    with pytest.raises(ConfigError, match="network: edge 'highway' .* ends at junction 'end', which the network does not define"):
        read_route(missing, ["highway"], roads=3)
    twice = tmp_path / "twice.net.xml"
    twice.write_text(text.replace('id="highway_1"', 'id="highway_0"', 1))
    with pytest.raises(ConfigError, match="network: lane id 'highway_0' appears twice"):
        read_route(twice, ["highway"], roads=3)


@pytest.mark.parametrize(
    ("route", "message"),
    [([], "route: expected a non-empty list"), (["ab", "ab"], "route: edge 'ab' appears more than once"),
     (["ab", "nowhere"], "route: 'nowhere' is not an edge"), ([":a_0"], "route: ':a_0' is not an edge")],
)
def test_bad_routes_name_the_key(nets, tmp_path: Path, route, message) -> None:
    net = nets.ring(tmp_path)
    with pytest.raises(ConfigError, match=re.escape(message)):
        read_route(net, route, roads=3)
