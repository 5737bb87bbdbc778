"""sumo-gui through TraCI: no hang at the first reload, a one-line error without a display,
and no sumo-gui process left behind, whatever way a run ends.

The GUI runs under a virtual X server (``Xvfb`` from Debian's ``xvfb`` package);
without it those tests are skipped and say so.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest

from quicr_traffic.errors import SimulatorError
from quicr_traffic.sumo.process import check_display
from tests.sumo.processes import running

REPO = Path(__file__).resolve().parents[2]
GUI_RUN = ["run", "sumo_highway", "--gui", "--seeds", "1", "--drivers", "5", "--algorithms", "quicr", "--no-plots"]

needs_xvfb = pytest.mark.skipif(
    shutil.which("Xvfb") is None,
    reason="no virtual X server: Xvfb is not installed (Debian: apt-get install -y xvfb)",
)


def cli(*args: str, env: dict[str, str], **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "quicr_traffic.cli", *args], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kwargs)


def base_env() -> dict[str, str]:
    # PYTHONFAULTHANDLER: a run that hangs can be made to print every thread's stack (SIGABRT).
    return {"PYTHONPATH": str(REPO), "PATH": f"{Path(sys.executable).parent}:/usr/bin:/bin",
            "PYTHONFAULTHANDLER": "1"}


def finish(proc: subprocess.Popen, gui: int, timeout: float) -> None:
    """Wait for the stopped run; if it does not end, fail saying who hung, with the run's stacks.

    communicate() also waits for sumo-gui, which inherits the run's pipes, so a
    timeout alone cannot tell a hung run from a sumo-gui left behind.
    """
    try:
        proc.communicate(timeout=timeout)
        return
    except subprocess.TimeoutExpired:
        pass
    state = "the run still runs" if proc.poll() is None else f"the run exited ({proc.returncode})"
    state += "; sumo-gui still runs" if running(gui) else "; sumo-gui has exited"
    if proc.poll() is None:
        proc.send_signal(signal.SIGABRT)  # the fault handler dumps the stacks to stderr
    if running(gui):
        os.kill(gui, signal.SIGKILL)
    _, stderr = proc.communicate(timeout=30)
    pytest.fail(f"no exit within {timeout} s of the signal: {state}\n{stderr[-4000:]}")


@pytest.fixture
def display() -> Iterator[str]:
    """A fresh Xvfb server; yields its DISPLAY value."""
    if shutil.which("Xvfb") is None:
        pytest.skip("no virtual X server: Xvfb is not installed (Debian: apt-get install -y xvfb)")
    read, write = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-nolisten", "tcp", "-screen", "0", "1024x768x24"],
                              pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as handle:
        number = handle.readline().strip()
    try:
        yield f":{number}"
    finally:
        server.terminate()
        server.wait(timeout=10)


def children(pid: int, name: str) -> list[int]:
    """Live processes called ``name`` whose parent is ``pid``."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            comm = stat.read_text().split("(", 1)[1].rsplit(")", 1)[0]
        except OSError:
            continue
        if int(fields[1]) == pid and comm == name and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


def wait_for(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.1)
    return predicate()


def test_no_display_is_one_line_and_exit_2_before_anything_is_written(tmp_path: Path) -> None:
    started = time.monotonic()
    proc = cli(*GUI_RUN, "--episodes", "2", "--out", str(tmp_path / "out"), env=base_env(), cwd=tmp_path)
    _, stderr = proc.communicate(timeout=120)
    # Main retried "Could not connect" for about two minutes and never named DISPLAY.
    assert time.monotonic() - started < 30
    assert proc.returncode == 2
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "needs a display" in lines[0] and "DISPLAY" in lines[0] and "xvfb-run" in lines[0]
    assert not (tmp_path / "out").exists()


def test_check_display(tmp_path: Path) -> None:
    with pytest.raises(SimulatorError, match="DISPLAY is not set"):
        check_display({})
    with pytest.raises(SimulatorError, match="DISPLAY=:7391 has no X server"):
        check_display({"DISPLAY": ":7391"})
    check_display({"DISPLAY": "remote.example:0"})  # not checkable here: left to sumo-gui


@needs_xvfb
def test_gui_run_finishes_every_episode_under_a_virtual_display(display: str, tmp_path: Path) -> None:
    # Main hung at the first reload: sumo-gui waited for a click on "start".
    proc = cli(*GUI_RUN, "--episodes", "3", "--out", str(tmp_path / "out"), env=base_env() | {"DISPLAY": display},
               cwd=tmp_path)
    try:
        _, stderr = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 0, stderr
    episodes = pd.read_parquet(tmp_path / "out" / "episodes.parquet")
    assert len(episodes) == 3 and (episodes["k_0"] + episodes[[f"k_{j}" for j in range(1, 9)]].sum(axis=1) == 5).all()


@needs_xvfb
@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM", "SIGKILL"])
def test_no_sumo_gui_is_left_behind_when_a_run_is_stopped(display: str, tmp_path: Path, how: str) -> None:
    proc = cli(*GUI_RUN, "--episodes", "100000", "--out", str(tmp_path / "out"),
               env=base_env() | {"DISPLAY": display}, cwd=tmp_path)
    try:
        assert wait_for(lambda: children(proc.pid, "sumo-gui"), 60), "sumo-gui did not start"
        (gui,) = children(proc.pid, "sumo-gui")
        time.sleep(1.0)  # let it get into the episodes
        proc.send_signal(getattr(signal, how))
        finish(proc, gui, 60)
        assert wait_for(lambda: not running(gui), 15), f"sumo-gui {gui} still runs after {how}"
        if how == "SIGINT":
            assert proc.returncode == 130
    finally:
        proc.kill()
        proc.communicate()
