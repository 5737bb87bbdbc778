"""SumoProcess: the child is reaped on every exit path, even a half-read TraCI reply."""

from __future__ import annotations

import os
import random
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
import pytest

pytest.importorskip("traci")

from quicr_traffic.scenario import packaged_networks  # noqa: E402
from quicr_traffic.sumo._deps import sumo_binary  # noqa: E402
from quicr_traffic.sumo.process import SumoProcess  # noqa: E402
from tests.sumo.processes import running  # noqa: E402


def _start(label: str) -> SumoProcess:
    network = packaged_networks() / "highway9.net.xml"
    return SumoProcess([sumo_binary("sumo"), "-n", str(network), "--no-step-log", "true"], label)


def test_close_reaps_the_child() -> None:
    process = _start("close-reaps")
    child = process._proc
    process.close()
    assert child.poll() is not None
    process.close()  # a second close is harmless


def test_close_does_not_hang_on_a_half_read_reply() -> None:
    """A signal that lands inside a TraCI read leaves the rest of a reply in the socket.

    TraCI's close then reads a length from the middle of that reply (here
    0x07000000 bytes); close() must still return, and reap the child, instead
    of waiting for bytes that are never sent.
    """
    process = _start("half-read")
    child = process._proc
    sock = process.connection._socket
    get_version = bytes([2, 0x00])  # [length, CMD_GETVERSION]
    sock.sendall(struct.pack("!i", 4 + len(get_version)) + get_version)
    header = b""
    while len(header) < 4:  # the whole message's length, as an interrupted read would have taken it
        header += sock.recv(4 - len(header))
    closer = threading.Thread(target=process.close, daemon=True)
    closer.start()
    closer.join(timeout=60)
    try:
        assert not closer.is_alive(), "close() is stuck reading a reply SUMO will never finish"
        assert child.poll() is not None
    finally:
        child.kill()
        child.wait()


@pytest.mark.parametrize("command", ["route.add", "vehicle.add", "simulationStep"])
def test_close_after_an_interrupted_exchange_returns_and_reaps_the_child(command: str) -> None:
    """A signal that lands while a command waits for its reply leaves that whole reply pending.

    TraCI's close then sends "close" and parses the pending reply as its answer,
    which raised struct.error: during a SIGTERM that error replaced the interrupt,
    and the run was retried instead of stopped (the sumo-gui stop test hung).
    """
    process = _start(f"interrupted-{command}")
    child = process._proc
    conn = process.connection
    conn.route.add("r0", ["highway"])
    real = conn._recvExact

    def signal_lands_here():  # the reply is sent by SUMO but never read, as after a signal
        conn._recvExact = real
        raise KeyboardInterrupt

    conn._recvExact = signal_lands_here
    with pytest.raises(KeyboardInterrupt):
        {"route.add": lambda: conn.route.add("r1", ["highway"]),
         "vehicle.add": lambda: conn.vehicle.add("v0", "r0"),
         "simulationStep": conn.simulationStep}[command]()
    try:
        process.close()  # must not raise: it runs while the interrupt unwinds
        assert child.poll() is not None
        assert process.connection is None
    finally:
        child.kill()
        child.wait()


def test_the_child_is_sumo_itself_not_the_wheels_python_wrapper() -> None:
    """The wheel's ``bin/sumo`` is a Python script that runs SUMO as its own child;
    terminating that script left SUMO (and sumo-gui windows) behind."""
    process = _start("real-binary")
    try:
        assert Path(os.readlink(f"/proc/{process.pid}/exe")).name == "sumo"
    finally:
        process.close()


#: Run in a child interpreter: an interrupt that lands inside fork() can leave that process's
#: logging lock held (an at-fork handler interrupted), which would hang later tests here.
_INTERRUPTED_START = """
import signal, sys, time
from pathlib import Path
from quicr_traffic.scenario import packaged_networks
from quicr_traffic.sumo._deps import sumo_binary
from quicr_traffic.sumo.process import SumoProcess

after, marker = float(sys.argv[1]), sys.argv[2]

def interrupt(signum, frame):
    raise KeyboardInterrupt

def left():
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            argv = cmdline.read_bytes().split(b"\\0")
        except OSError:
            continue
        if marker.encode() in argv and Path(argv[0].decode(errors="replace")).name == "sumo":
            found.append(int(cmdline.parent.name))
    return found

signal.signal(signal.SIGALRM, interrupt)
signal.setitimer(signal.ITIMER_REAL, after)
try:
    SumoProcess([sumo_binary("sumo"), "-n", str(packaged_networks() / "highway9.net.xml"), "--seed", marker],
                "interrupted").close()
except KeyboardInterrupt:
    pass
signal.setitimer(signal.ITIMER_REAL, 0)
deadline = time.monotonic() + 15
while left() and time.monotonic() < deadline:
    time.sleep(0.1)
# Checked before this process exits: its exit would end SUMO through the parent-death signal.
print("left", *left(), flush=True)
"""


@pytest.mark.parametrize("after", [0.01, 0.2, 0.6])
def test_an_interrupt_while_connecting_leaves_no_sumo_behind(after: float, tmp_path) -> None:
    marker = str(random.randrange(10**8, 10**9))  # a seed no other SUMO on the machine uses
    repo = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-c", _INTERRUPTED_START, str(after), marker], capture_output=True,
                          text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(repo)}, cwd=tmp_path)
    (line,) = [line for line in proc.stdout.splitlines() if line.startswith("left")]
    assert line == "left", proc.stderr


def test_the_child_dies_with_a_killed_parent(tmp_path) -> None:
    """SIGKILL leaves the parent no cleanup: the kernel's parent-death signal must end SUMO."""
    script = (
        "import os, signal\n"
        "from quicr_traffic.scenario import packaged_networks\n"
        "from quicr_traffic.sumo._deps import sumo_binary\n"
        "from quicr_traffic.sumo.process import SumoProcess\n"
        "p = SumoProcess([sumo_binary('sumo'), '-n', str(packaged_networks() / 'highway9.net.xml')], 'orphan')\n"
        "print('child', p.pid, flush=True)\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    repo = Path(__file__).resolve().parents[2]
    parent = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                            env={**os.environ, "PYTHONPATH": str(repo)}, cwd=tmp_path)
    assert parent.returncode == -signal.SIGKILL, parent.stderr
    (child,) = [int(line.split()[1]) for line in parent.stdout.splitlines() if line.startswith("child ")]
    deadline = time.monotonic() + 15
    while running(child) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not running(child)
