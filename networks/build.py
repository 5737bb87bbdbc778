"""Rebuild every ``*.net.xml`` in this folder from its plain-XML sources.

Each network ``NAME`` is described by ``NAME.nod.xml`` (nodes) and ``NAME.edg.xml``
(edges, with one ``<lane index= speed=>`` child per lane); this script runs
``netconvert`` on every such pair and writes ``NAME.net.xml`` next to them.

Run it as ``python networks/build.py`` with the project's Python. The
``netconvert`` binary is taken from the running interpreter's ``bin`` folder
(where the ``eclipse-sumo`` wheel puts it), else from ``sumolib.checkBinary``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def find_netconvert() -> str:
    """Return the path of the ``netconvert`` binary to use.

    Returns:
        The path next to ``sys.executable`` if it exists, else what
        ``sumolib.checkBinary("netconvert")`` finds.
    """
    beside = Path(sys.executable).parent / "netconvert"
    if beside.exists():
        return str(beside)
    import sumolib

    return sumolib.checkBinary("netconvert")


def build(name: str, netconvert: str) -> Path:
    """Build ``NAME.net.xml`` from ``NAME.nod.xml`` and ``NAME.edg.xml``.

    Args:
        name: Network name, the common stem of the plain-XML files.
        netconvert: Path of the ``netconvert`` binary.

    Returns:
        The path of the written ``.net.xml``.
    """
    out = HERE / f"{name}.net.xml"
    cmd = [
        netconvert,
        "--node-files", f"{name}.nod.xml",
        "--edge-files", f"{name}.edg.xml",
        "--output-file", out.name,
        "--no-turnarounds", "true",
    ]
    if name.startswith("ring"):
        # Junctions without corner detail keep a ring's junction lanes at full speed
        # (networks/make_rings.py explains the ring's geometry).
        cmd += ["--junctions.corner-detail", "0"]
    # Relative paths from the networks folder keep absolute paths out of the
    # header that netconvert writes into the checked-in file.
    subprocess.run(cmd, check=True, cwd=HERE)
    return out


def main() -> int:
    """Build every network found in this folder; return the exit status."""
    netconvert = find_netconvert()
    names = sorted(p.name[: -len(".nod.xml")] for p in HERE.glob("*.nod.xml"))
    for name in names:
        print(f"built {build(name, netconvert).relative_to(HERE.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
