"""Lazy imports of the SUMO Python packages and lookup of SUMO binaries.

Nothing here runs at import time of :mod:`quicr_traffic.sumo`; each function
imports its package on first call, so ``import quicr_traffic`` never needs SUMO.
"""

from __future__ import annotations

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


def sumo_binary(name: str) -> str:
    """Return the path of a SUMO binary such as ``sumo`` or ``sumo-gui``.

    The binary next to the running interpreter wins (the ``eclipse-sumo`` wheel
    installs it into the environment's ``bin``); otherwise
    ``sumolib.checkBinary`` looks for it.

    Args:
        name: Binary name, e.g. ``"sumo"``, ``"sumo-gui"``, ``"netconvert"``.

    Raises:
        DependencyError: the binary cannot be found.
    """
    beside = Path(sys.executable).parent / name
    if beside.is_file():
        return str(beside)
    found = import_sumolib().checkBinary(name)
    if not Path(found).is_file():
        raise DependencyError(f"SUMO binary {name!r} not found: {_INSTALL_HINT}")
    return found
