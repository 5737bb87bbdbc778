"""The installed package, as a user gets it from `pip install .` or `pip install -e .`: built-in scenarios and networks.

The other CLI tests put the repository on PYTHONPATH; these run the installed
`quicr-traffic` console script with no PYTHONPATH, from an empty folder, so a
packaging mistake (a scenario or .net.xml left out of the wheel) fails here. The
assertions hold whichever way the package was installed: where the network lives
is asked of the installed package itself, not assumed to be site-packages.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

SCRIPT = Path(sys.executable).parent / "quicr-traffic"
pytestmark = pytest.mark.skipif(not SCRIPT.exists(), reason="quicr-traffic is not installed in this environment")


def run_installed(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    return subprocess.run([str(SCRIPT), *args], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)


def installed_network(tmp_path: Path) -> Path:
    """Where the installed package (wheel or editable) finds the built-in SUMO network."""
    code = "from quicr_traffic import scenario; print(scenario.builtin('sumo_highway').sumo.network_path().resolve())"
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120, check=True)
    return Path(proc.stdout.strip())


def test_installed_package_lists_its_builtin_scenarios(tmp_path: Path) -> None:
    proc = run_installed(tmp_path, "scenarios")
    assert proc.returncode == 0, proc.stderr
    for name in ("traffic_50", "traffic_scaling", "single_step", "sumo_highway"):
        assert name in proc.stdout


@pytest.mark.faults
def test_installed_package_runs_the_default_and_the_sumo_builtin(tmp_path: Path) -> None:
    proc = run_installed(tmp_path, "run", "--seeds", "1", "--episodes", "5", "--workers", "1", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    episodes = pd.read_parquet(tmp_path / "results" / "traffic-50" / "episodes.parquet")
    assert len(episodes) == 4 * 5
    proc = run_installed(tmp_path, "run", "sumo_highway", "--seeds", "1", "--episodes", "2", "--algorithms", "quicr",
                         "--workers", "1", "--no-plots", "--out", "sumo")
    assert proc.returncode == 0, proc.stderr
    # libsumo warns on import when pyarrow is not the series it was built against, advising to
    # uninstall it; pyproject pins that series (a libsumo built against another fails here).
    assert "pyarrow" not in proc.stdout + proc.stderr, proc.stdout + proc.stderr
    config = (tmp_path / "sumo" / "config.toml").read_text()
    # Package-relative, so that a colleague's installation resolves it to its own copy.
    assert 'network = "package:highway9.net.xml"' in config
    first = pd.read_parquet(tmp_path / "sumo" / "episodes.parquet")
    assert len(first) == 2
    proc = run_installed(tmp_path, "run", "sumo/config.toml", "--workers", "1", "--no-plots", "--out", "again")
    assert proc.returncode == 0, proc.stderr
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "again" / "episodes.parquet"), first)
