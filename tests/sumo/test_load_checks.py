"""What used to fail or go wrong in the middle of a SUMO run is refused when the scenario loads.

Each case is a real scenario file (and, where needed, a real netconvert-built
network) that main accepted and then failed on, or silently mis-ran, later.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from quicr_traffic import scenario as scenario_io
from quicr_traffic.errors import ScenarioError

REPO = Path(__file__).resolve().parents[2]
HIGHWAY3 = REPO / "networks" / "highway3.net.xml"

# A 3-road SUMO scenario on the file's own network; {network} and {extra} are filled in.
TEMPLATE = """
name = "own"
model = "sumo"
[roads]
capacity = [10, 10, 10]
weight = [1, 5, 10]
[drivers]
count = {drivers}
[episode]
horizon = {horizon}
[learning]
algorithms = ["quicr"]
episodes = 2
seeds = 1
[sumo]
network = "{network}"
{extra}
"""


def scenario_text(network: str, extra: str = "", *, drivers: int = 12, horizon: int = 2) -> str:
    return TEMPLATE.format(network=network, extra=extra, drivers=drivers, horizon=horizon)


def run_cli(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "quicr_traffic.cli", "run", *args],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )


def bus_lane_net(nets, folder: Path) -> Path:
    return nets.straight(folder, lengths=(6000.0,), lanes=3, allow={1: "bus"})


def missing_junction_net(nets, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "missing.net.xml"
    path.write_text(re.sub(r'<junction id="end"[^>]*/>', "", HIGHWAY3.read_text()))
    return path


def duplicate_lane_net(nets, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "twice.net.xml"
    path.write_text(HIGHWAY3.read_text().replace('id="highway_1"', 'id="highway_0"', 1))
    return path


def shifted_net(nets, folder: Path) -> Path:
    shift = "".join(f'<connection from="e0" to="e1" fromLane="{j}" toLane="{max(j - 1, 0)}"/>' for j in range(3))
    return nets.straight(folder, lengths=(3000.0, 3000.0), lanes=3, connections=shift)


CASES = {
    # decision_interval not a multiple of step_length (main: an error inside the worker)
    "interval": (None, 'route = ["highway"]\ndecision_interval = 10.0\nstep_length = 0.3',
                 "[sumo].decision_interval: 10.0 s is not a whole multiple of step_length 0.3 s"),
    # a lane among the roads that passenger cars may not use (main: "Invalid departLane")
    "bus_lane": (bus_lane_net, 'route = ["e0"]', "[sumo].network: lane 'e0_1' (road 1) does not allow passenger cars"),
    "background": (None, 'route = ["highway"]\nbackground_vehicles = 2000',
                   "[sumo].background_vehicles: 12 agents on 3 lanes and 2000 background vehicles"),
    "missing_junction": (missing_junction_net, 'edge = "highway"',
                         "[sumo].network: edge 'highway' of"),
    "duplicate_lane": (duplicate_lane_net, 'edge = "highway"', "[sumo].network: lane id 'highway_0' appears twice"),
    "shifted_lanes": (shifted_net, 'route = ["e0", "e1"]',
                      "[sumo].route: lane 1 of edge 'e0' does not continue on lane 1 of the next edge 'e1'"),
    # 3 km: 1000 m of start region + 8 decisions x 10 s at up to 1.3 x 30 m/s does not fit
    "drive_off": (None, 'route = ["highway"]', "[sumo].route: vehicles would drive off the end: 3000 m"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_run_time_failures_are_refused_at_load_time(nets, tmp_path: Path, case: str) -> None:
    build, extra, message = CASES[case]
    network = build(nets, tmp_path / "net") if build else HIGHWAY3
    horizon = 8 if case == "drive_off" else 2
    path = tmp_path / f"{case}.toml"
    path.write_text(scenario_text(str(network), extra, horizon=horizon))
    with pytest.raises(ScenarioError) as info:
        scenario_io.load(path)
    assert message in str(info.value) and str(path) in str(info.value)


@pytest.mark.parametrize("case", ["bus_lane", "drive_off"])
def test_the_cli_prints_one_line_exits_2_and_writes_nothing(nets, tmp_path: Path, case: str) -> None:
    build, extra, message = CASES[case]
    network = build(nets, tmp_path / "net") if build else HIGHWAY3
    path = tmp_path / "bad.toml"
    path.write_text(scenario_text(str(network), extra, horizon=8 if case == "drive_off" else 2))
    proc = run_cli(tmp_path, str(path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0] and "bad.toml" in lines[0]
    assert not (tmp_path / "out").exists()


def test_a_ring_is_exempt_from_the_drive_off_check(nets, tmp_path: Path) -> None:
    ring = nets.ring(tmp_path / "net", length=600.0)
    path = tmp_path / "ring.toml"
    path.write_text(scenario_text(str(ring), 'route = ["ab", "ba"]\nstart_region = 600.0', horizon=50))
    s = scenario_io.load(path)
    assert s.sumo.route == ("ab", "ba") and s.sumo.config().route == ("ab", "ba")
    # The same 50 decisions on half of the ring, an open route, would drive off it.
    path.write_text(scenario_text(str(ring), 'route = ["ab"]\nstart_region = 100.0', horizon=50))
    with pytest.raises(ScenarioError, match="vehicles would drive off the end"):
        scenario_io.load(path)


def test_edge_is_short_for_a_one_edge_route_and_not_both(tmp_path: Path) -> None:
    path = tmp_path / "edge.toml"
    path.write_text(scenario_text(str(REPO / "networks" / "highway9.net.xml"), 'edge = "highway"').replace(
        "capacity = [10, 10, 10]", "capacity = [10, 10, 10]"))
    assert scenario_io.load(path).sumo.route == ("highway",)
    path.write_text(scenario_text(str(REPO / "networks" / "highway9.net.xml"), 'edge = "highway"\nroute = ["highway"]'))
    with pytest.raises(ScenarioError, match=r"\[sumo\].edge: give either edge or route, not both"):
        scenario_io.load(path)


def test_a_sumo_scenario_without_a_network_uses_the_packaged_default(tmp_path: Path) -> None:
    # Main resolved the default "../networks/highway9.net.xml" against the user's folder.
    path = tmp_path / "mine" / "default.toml"
    path.parent.mkdir()
    path.write_text('name = "mine"\nmodel = "sumo"\n[sumo]\ndecision_interval = 10.0\n')
    s = scenario_io.load(path)
    assert s.sumo.network == "package:highway9.net.xml"
    assert s.sumo.network_path() == scenario_io.packaged_networks() / "highway9.net.xml" and s.sumo.network_path().is_file()
    assert 'network = "package:highway9.net.xml"' in scenario_io.to_toml(s)


def test_config_toml_stores_a_user_network_relative_to_the_results_folder(nets, tmp_path: Path) -> None:
    # A colleague gets the project folder (network + results) and reruns config.toml.
    project = tmp_path / "project"
    network = nets.straight(project / "nets", lengths=(6000.0,), lanes=3)
    path = project / "own.toml"
    path.write_text(scenario_text("nets/stretch.net.xml", 'route = ["e0"]', drivers=6))
    proc = run_cli(tmp_path, str(path), "--out", str(project / "results"), "--workers", "1", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    config = (project / "results" / "config.toml").read_text()
    assert 'network = "../nets/stretch.net.xml"' in config and str(tmp_path) not in config.split("\n", 2)[2]
    moved = tmp_path / "colleague"
    project.rename(moved)
    assert not network.exists()
    proc = run_cli(tmp_path, str(moved / "results" / "config.toml"), "--out", str(moved / "rerun"),
                   "--workers", "1", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    assert (moved / "rerun" / "episodes.parquet").read_bytes() == (moved / "results" / "episodes.parquet").read_bytes()


def test_a_copied_project_resumes_its_finished_runs_on_its_own_network(nets, tmp_path: Path) -> None:
    # The scenario digest named the network by absolute path, so a copy of a project folder
    # recomputed every finished run of a user's network; it now names the file and the record
    # holds its contents.
    project = tmp_path / "project"
    nets.straight(project / "nets", lengths=(6000.0,), lanes=3)
    path = project / "own.toml"
    path.write_text(scenario_text("nets/stretch.net.xml", 'route = ["e0"]', drivers=6))
    proc = run_cli(tmp_path, str(path), "--out", str(project / "results"), "--workers", "1", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    copy = tmp_path / "copy"
    shutil.copytree(project, copy)
    before = (copy / "results" / "episodes.parquet").read_bytes()
    proc = run_cli(tmp_path, str(copy / "results" / "config.toml"), "--out", str(copy / "results"),
                   "--workers", "1", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    assert "0 runs computed" in proc.stdout + proc.stderr
    assert (copy / "results" / "episodes.parquet").read_bytes() == before
    # Another network of the same name, with other contents, is a change the copy must not miss.
    network = copy / "nets" / "stretch.net.xml"
    network.write_text(network.read_text().replace('speed="30.00"', 'speed="20.00"'))
    proc = run_cli(tmp_path, str(copy / "results" / "config.toml"), "--out", str(copy / "results"),
                   "--workers", "1", "--no-plots")
    assert proc.returncode == 2 and "changed" in proc.stderr
def test_a_missing_network_of_a_drivers_template_names_the_counts_that_have_one(tmp_path: Path) -> None:
    proc = run_cli(tmp_path, "sumo_ring", "--drivers", "60", "--out", "out")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quicr-traffic: error: ")
    assert lines[0].endswith("ring9_n60.net.xml' does not exist; the shipped networks ring9_n{drivers}.net.xml "
                             "are for 40, 50, 100, 200, 300, 400, 500 drivers")
    assert not (tmp_path / "out").exists()
    # A template of the user's own: only regular files named for a count are counted.
    nets = tmp_path / "nets"
    nets.mkdir()
    for name in ("own_n12.net.xml", "own_n30.net.xml", "own_nx.net.xml", "other_n5.net.xml"):
        (nets / name).write_bytes(HIGHWAY3.read_bytes())
    (nets / "own_n7.net.xml").mkdir()
    path = tmp_path / "own.toml"
    path.write_text(scenario_text("nets/own_n{drivers}.net.xml", 'edge = "highway"', drivers=20))
    with pytest.raises(ScenarioError) as info:
        scenario_io.load(path)
    assert str(info.value).endswith(f"does not exist; the networks own_n{{drivers}}.net.xml in {str(nets.resolve())!r} "
                                    "are for 12, 30 drivers")
    # No count has a network: the message is as it was.
    path.write_text(scenario_text("nets/none_n{drivers}.net.xml", 'edge = "highway"', drivers=20))
    with pytest.raises(ScenarioError, match=r"none_n20.net.xml' does not exist$"):
        scenario_io.load(path)


def test_drive_off_boundary_by_hand() -> None:
    from quicr_traffic.errors import ConfigError
    from quicr_traffic.sumo import SumoConfig
    from quicr_traffic.sumo.checks import check_setup

    config = SumoConfig(network=REPO / "networks" / "highway9.net.xml")
    # 1000 m start region + T x 10 s x 1.3 x 30 m/s <= 8000 m holds up to T = 17 (7630 m).
    assert check_setup(config, roads=9, drivers=50, horizon=17).length == 8000.0
    with pytest.raises(ConfigError, match=r"8000 m of route \['highway'\] is less than .* \(8020 m\)"):
        check_setup(config, roads=9, drivers=50, horizon=18)
    # 2700 agents on 9 lanes: 300 per lane start over 3000 m, not 1000: then T = 12 (7680 m) is the most.
    check_setup(config, roads=9, drivers=2700, horizon=12)
    with pytest.raises(ConfigError, match=r"the 3000 m start region"):
        check_setup(config, roads=9, drivers=2700, horizon=13)
    # 800 vehicles per lane is the most 8000 m hold at 10 m each.
    with pytest.raises(ConfigError, match="drivers: 7209 agents on 9 lanes .* need 801.0 places per lane"):
        check_setup(config, roads=9, drivers=7209, horizon=1)
