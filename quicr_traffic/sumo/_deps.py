"""Lazy imports of the SUMO Python packages and lookup of SUMO binaries.

Nothing here runs at import time of :mod:`quicr_traffic.sumo`; each function
imports its package on first call, so ``import quicr_traffic`` never needs SUMO.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

from quicr_traffic.errors import DependencyError

_INSTALL_HINT = "pip install libsumo sumolib traci eclipse-sumo"


def import_libsumo() -> ModuleType:
    """Return the ``libsumo`` module.

    Raises:
        DependencyError: libsumo is not installed.
    """
    try:
        import libsumo
    except ImportError as exc:
        raise DependencyError(f"the SUMO backend needs libsumo: {_INSTALL_HINT}") from exc
    return libsumo


def import_traci() -> ModuleType:
    """Return the ``traci`` module (used for ``gui=True`` and ``use_traci=True``).

    Raises:
        DependencyError: traci is not installed.
    """
    try:
        import traci
    except ImportError as exc:
        raise DependencyError(f"the SUMO TraCI backend needs traci: {_INSTALL_HINT}") from exc
    return traci


def import_sumolib() -> ModuleType:
    """Return the ``sumolib`` module (used to read the network).

    Raises:
        DependencyError: sumolib is not installed.
    """
    try:
        import sumolib
    except ImportError as exc:
        raise DependencyError(f"the SUMO backend needs sumolib: {_INSTALL_HINT}") from exc
    return sumolib


def _wheel_home() -> Path | None:
    """The ``eclipse-sumo`` wheel's SUMO_HOME, found without importing the package.

    Importing ``sumo`` writes SUMO_HOME and PROJ_LIB into ``os.environ``: a side
    effect this package does not want at lookup time.
    """
    try:
        spec = importlib.util.find_spec("sumo")
    except (ImportError, ValueError):
        return None
    for folder in (spec.submodule_search_locations or []) if spec else []:
        if (Path(folder) / "bin").is_dir():
            return Path(folder)
    return None


def sumo_binary(name: str) -> str:
    """Return the path of a SUMO binary such as ``sumo`` or ``sumo-gui``.

    The ``eclipse-sumo`` wheel's own binary wins. The wheel also puts an entry
    point of that name into the environment's ``bin``, but that is a Python
    wrapper that runs the binary as *its* child: terminating the wrapper left
    the real sumo-gui running, orphaned, and each start paid a Python startup.
    Then the file next to the running interpreter, then what
    ``sumolib.checkBinary`` finds.

    Args:
        name: Binary name, e.g. ``"sumo"``, ``"sumo-gui"``, ``"netconvert"``.

    Raises:
        DependencyError: the binary cannot be found.
    """
    home = _wheel_home()
    if home is not None and (home / "bin" / name).is_file():
        return str(home / "bin" / name)
    beside = Path(sys.executable).parent / name
    if beside.is_file():
        return str(beside)
    found = import_sumolib().checkBinary(name)
    if not Path(found).is_file():
        raise DependencyError(f"SUMO binary {name!r} not found: {_INSTALL_HINT}")
    return found


def child_environment() -> dict[str, str]:
    """The environment for a SUMO child process: ours, plus the wheel's SUMO_HOME
    and PROJ_LIB where they are unset (what the wheel's wrapper scripts set)."""
    env = dict(os.environ)
    home = _wheel_home()
    if home is not None:
        env.setdefault("SUMO_HOME", str(home))
        if not env.get("PROJ_LIB") and not env.get("PROJ_DATA"):
            env["PROJ_LIB"] = env["PROJ_DATA"] = str(home / "data" / "proj")
    return env
