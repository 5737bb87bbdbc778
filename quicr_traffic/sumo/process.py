"""``sumo`` or ``sumo-gui`` as a child process driven over TraCI, never left behind.

traci.start() would launch the process itself, but then nothing ties the
child's life to ours: a killed run left sumo-gui windows open. Here the child
is started with a parent-death signal (Linux), :meth:`SumoProcess.close`
terminates it on every exit path, and a child that dies while we connect fails
at once instead of after a minute of retries.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from quicr_traffic.errors import SimulatorError
from quicr_traffic.sumo._deps import child_environment, import_sumolib, import_traci

#: Seconds to wait for the child to exit after a close request, then after SIGTERM.
_EXIT_WAIT = 5.0
#: Attempts with a fresh port when the chosen one turned out to be taken.
_PORT_ATTEMPTS = 3


def check_display(environ: dict[str, str] | None = None) -> None:
    """Refuse to start sumo-gui where no X display is reachable.

    Args:
        environ: Environment to inspect (default: ``os.environ``).

    Raises:
        SimulatorError: ``DISPLAY`` is unset, or names a local display whose
            socket does not exist; the message says how to get a virtual one.
    """
    env = os.environ if environ is None else environ
    display = env.get("DISPLAY", "")
    hint = ("on a machine without a screen, run under a virtual X server: xvfb-run -a quicr-traffic run ... "
            "(or xvfb-run -a python your_script.py)")
    if not display:
        raise SimulatorError(f"sumo-gui (--gui, or an env's render_mode=\"human\") needs a display, and DISPLAY is not set; {hint}")
    host, _, number = display.rpartition(":")
    number = number.split(".")[0]
    if host in ("", "unix") and number.isdigit() and not Path(f"/tmp/.X11-unix/X{number}").exists():
        raise SimulatorError(f"sumo-gui (--gui, or an env's render_mode=\"human\") needs a display, and DISPLAY={display} "
                             f"has no X server; {hint}")


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    # PR_SET_PDEATHSIG = 1: the kernel signals the child when its parent dies, even when
    # the parent is killed with SIGKILL and runs no cleanup. SIGKILL, not SIGTERM: a SUMO
    # left mid-conversation by a dead client was seen spinning on, ignoring SIGTERM, and
    # nobody is left to read what a graceful exit would write.
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)


class SumoProcess:
    """One ``sumo``/``sumo-gui`` child process and its TraCI connection.

    Args:
        command: The binary and its options (``--remote-port`` is added).
        label: TraCI connection label, unique among this process's connections.

    Raises:
        SimulatorError: the child could not be started or connected to.
    """

    def __init__(self, command: list[str], label: str) -> None:
        traci = import_traci()
        self._traci = traci
        self._proc: subprocess.Popen[bytes] | None = None
        self.connection: Any = None
        preexec = _die_with_parent if sys.platform.startswith("linux") else None
        failure = "no attempt made"
        for _ in range(_PORT_ATTEMPTS):
            port = import_sumolib().miscutils.getFreeSocketPort()
            self._proc = subprocess.Popen([*command, "--remote-port", str(port)], preexec_fn=preexec,
                                          env=child_environment())
            try:
                traci.init(port, label=label, proc=self._proc, doSwitch=False)
                self.connection = traci.getConnection(label)
                return
            except (traci.exceptions.TraCIException, traci.exceptions.FatalTraCIError, OSError) as exc:
                failure = f"{type(exc).__name__}: {exc}"
                self._stop(graceful=False)
            except BaseException:  # Ctrl-C while connecting: the child must not outlive us
                self._stop(graceful=False)
                raise
                if self._proc.returncode not in (None, 0, -signal.SIGTERM, -signal.SIGKILL):
                    # The child ran and failed by itself (bad option, no display, ...): no port retry helps.
                    break
        raise SimulatorError(f"{command[0]} failed to start over TraCI ({failure}; exit status {self._proc.returncode})")

    @property
    def pid(self) -> int | None:
        """The child's process id (None before it started)."""
        return None if self._proc is None else self._proc.pid

    def close(self) -> None:
        """Close the connection and make sure the child has exited; safe to call again."""
        conn, self.connection = self.connection, None
        graceful = conn is not None
        if conn is not None:
            try:
                conn.close(wait=False)
            except Exception:  # noqa: BLE001 - any failure here means the child must be stopped by force
                # Either the child is gone already, or a signal (Ctrl-C, SIGTERM) landed while
                # an exchange was in flight: TraCI then reads that exchange's pending reply as
                # the answer to "close" and fails to parse it (struct.error, seen with sumo-gui).
                # That failure must not replace the interrupt being unwound, or the run would
                # be retried instead of stopped; the socket's state is unknown, so drop it.
                graceful = False
                sock = getattr(conn, "_socket", None)
                if sock is not None:
                    sock.close()
        self._stop(graceful=graceful)

    def _stop(self, *, graceful: bool) -> None:
        """Reap the child: after a close request give it time to exit, then SIGTERM, then SIGKILL."""
        proc = self._proc
        if proc is None or proc.poll() is not None:
            return
        try:
            if not graceful:
                raise subprocess.TimeoutExpired(proc.args, 0)
            proc.wait(timeout=_EXIT_WAIT)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(timeout=_EXIT_WAIT)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
