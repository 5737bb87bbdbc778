"""The SUMO guide's "Your own SUMO network" recipe (docs/sumo.md), performed step by step from its own text.

Every file the section names (a line "`my_nets/NAME`..." followed by a fenced block)
is written as printed, and every line of its ``sh`` blocks is run, with the wheel's
``netconvert`` and this interpreter's ``quicr-traffic``. Editing the recipe edits the test.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pandas as pd

from quicr_traffic.sumo._deps import sumo_binary

REPO = Path(__file__).resolve().parents[2]
SECTION = "## Your own SUMO network"


def recipe() -> tuple[dict[str, str], list[str]]:
    """The section's files (path -> text) and its shell commands, in order."""
    readme = (REPO / "docs" / "sumo.md").read_text(encoding="utf-8")
    start = readme.index(SECTION)
    end = readme.find("\n## ", start + len(SECTION))
    text = readme[start : end if end > 0 else None]
    files: dict[str, str] = {}
    commands: list[str] = []
    lines = text.splitlines()
    previous = ""  # the first line of the paragraph before a block: it names the block's file
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("```"):
            language = line[3:].strip()
            end = lines.index("```", i + 1)
            body = lines[i + 1 : end]
            name = re.match(r"^`(my_nets/[^`]+)`", previous)
            if language == "sh":
                commands += [c for c in body if c.strip() and not c.startswith("#")]
            elif name:
                files[name.group(1)] = "\n".join(body) + "\n"
            i = end + 1
            continue
        if line.strip() and (i == 0 or not lines[i - 1].strip()):
            previous = line
        i += 1
    return files, commands


def test_the_readme_recipe_builds_and_runs_a_highway_and_a_ring(tmp_path: Path) -> None:
    files, commands = recipe()
    assert sorted(files) == ["my_nets/highway4.edg.xml", "my_nets/highway4.nod.xml", "my_nets/highway4.toml",
                             "my_nets/ring3.edg.xml", "my_nets/ring3.nod.xml", "my_nets/ring3.toml"]
    assert [c.split()[:2] for c in commands] == [["netconvert", "-n"], ["netconvert", "-n"],
                                                 ["quicr-traffic", "calibrate"], ["quicr-traffic", "run"],
                                                 ["quicr-traffic", "run"]]
    for name, body in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(body)
    program = {"netconvert": [sumo_binary("netconvert")], "quicr-traffic": [sys.executable, "-m", "quicr_traffic.cli"]}
    printed = {}
    for command in commands:
        head, *args = shlex.split(command)
        proc = subprocess.run([*program[head], *args], cwd=tmp_path, capture_output=True, text=True, timeout=600,
                              env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
        assert proc.returncode == 0, f"{command}\n{proc.stderr}"
        printed[command] = proc.stdout + proc.stderr
    for name, roads, drivers in (("highway4", 4, 40), ("ring3", 3, 30)):
        out = tmp_path / "results" / name
        episodes = pd.read_parquet(out / "episodes.parquet")
        assert len(episodes) == 2 * 100 and set(episodes["algorithm"]) == {"quicr", "dl"}
        assert (episodes[[f"k_{j}" for j in range(roads)]].sum(axis=1) == drivers).all()
        # Nobody drove off the highway's end; nobody left the ring.
        assert (episodes["missing"] == 0).all() and (episodes["arrived"] == 0).all()
        assert (episodes["completed_shifts"] <= episodes["requested_shifts"]).all()
        assert (episodes["mean_speed"] > 5).all()
        for run in ("quicr", "dl"):
            for episode in (0, 99):
                assert (out / "snapshots" / f"{run}-n{drivers}-s0-e{episode}.png").is_file()
        # The network is named relative to the results folder.
        assert f'network = "../../my_nets/{name}.net.xml"' in (out / "config.toml").read_text()

    # The ring runs on its own calibration, so its model optimum is SUMO's best allocation: the learners'
    # measured utility over the measured optimum stays at or below 1, up to one allocation's seed-to-seed
    # noise (about 3 %). Uncalibrated, this ring printed 1.58 (DL) and 1.09 (QUICR).
    ring_run = next(c for c in commands if "ring3.toml" in c and " run " in f" {c} ")
    assert "Calibrate the lanes first" not in printed[ring_run]
    summary = pd.read_csv(tmp_path / "results" / "ring3" / "summary.csv")
    assert summary["final_measured_mean"].notna().all()
    assert (summary["final_measured_mean"] <= 1.03).all(), summary[["algorithm", "final_measured_mean"]]
    assert (tmp_path / "my_nets" / "ring3_calibration" / "calibration.csv").is_file()
