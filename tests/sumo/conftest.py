"""Shared fixtures of the SUMO backend tests (real libsumo, no mocks).

libsumo holds one simulation per process, so every test opens its
:class:`~quicr_traffic.sumo.SumoHighway` in a ``with`` block and never two at once.
"""

from __future__ import annotations

from pathlib import Path

import pytest

NETWORKS = Path(__file__).resolve().parents[2] / "networks"


@pytest.fixture
def highway3() -> Path:
    """The 3-lane, 3 km test network."""
    return NETWORKS / "highway3.net.xml"


@pytest.fixture
def highway9() -> Path:
    """The 9-lane, 8 km network of the default road set."""
    return NETWORKS / "highway9.net.xml"
