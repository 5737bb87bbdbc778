"""Files shipped with quicr-traffic: the built-in scenarios, networks and calibration tables.

An installed wheel carries them inside the package (``quicr_traffic/scenarios/``,
``quicr_traffic/networks/``: the top-level folders mapped in by pyproject.toml); a
source checkout has them in the repository's ``scenarios/`` and ``networks/``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Final

#: ``package:NAME`` names a network or calibration table shipped with quicr-traffic.
PACKAGED: Final = "package:"


def _package() -> Path:
    return Path(__file__).resolve().parent


def builtin_paths() -> list[Path]:
    """Paths of the shipped scenario files, sorted."""
    package = _package()
    for folder in (package / "scenarios", package.parent / "scenarios"):
        if folder.is_dir():
            return sorted(folder.glob("*.toml"))
    return []


def packaged_networks() -> Path:
    """The folder of the networks (and calibration tables) shipped with quicr-traffic."""
    package = _package()
    installed = package / "networks"
    return installed if installed.is_dir() else package.parent / "networks"


def canonical(name: str, source: Path | None) -> str:
    """``package:NAME`` for a packaged file, else an absolute path (relative ones against ``source``).

    A path that points into the packaged folder becomes ``package:NAME`` too, so that a
    resolved scenario, its ``config.toml`` and its digest do not depend on where
    quicr-traffic is installed.
    """
    if name.startswith(PACKAGED):
        return name
    path = Path(name)
    if not path.is_absolute():
        if source is None:
            return name
        path = Path(source).parent / path
    path = path.resolve()
    if path.parent == packaged_networks().resolve():
        return PACKAGED + path.name
    return str(path)


def resolve(name: str) -> Path:
    """The file a ``package:NAME`` (or plain path) string names."""
    return packaged_networks() / name[len(PACKAGED):] if name.startswith(PACKAGED) else Path(name)


def as_written_in(path: str | Path, source: Path | None) -> str:
    """How the scenario file ``source`` names the file ``path``, so that :func:`canonical` finds it again.

    ``package:NAME`` for a packaged file; a path relative to the scenario file's folder; an
    absolute path when there is no scenario file, or it is a built-in (its folder is the package's,
    and a copy of it lives elsewhere).
    """
    absolute = Path(path).resolve()
    packaged = canonical(str(absolute), None)
    if packaged.startswith(PACKAGED):
        return packaged
    source = None if source is None else Path(source)
    if source is None or source.resolve() in {p.resolve() for p in builtin_paths()}:
        return absolute.as_posix()
    try:
        return Path(os.path.relpath(absolute, source.parent.resolve())).as_posix()
    except ValueError:  # another drive (Windows): no relative path
        return absolute.as_posix()
