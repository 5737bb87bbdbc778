"""The package's shape: its imports form no circle, and every import runs down the layers.

Every import statement counts, including those inside functions and under
``if TYPE_CHECKING:`` (as the before-stop hook counts them): a lazy import is still a
dependency. A model is reached from above only through the registry
(:mod:`quicr_traffic.models`), which imports model modules by name, not by statement.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: The layers, bottom first. A module may import modules of its own layer or below.
LAYERS: list[tuple[str, set[str]]] = [
    ("foundations", {
        "errors", "streams", "traces", "progress", "paths", "safe_io", "tables", "table_files", "tasks", "models",
        "curves",
        "sumo.layout", "sumo.snapshots", "sumo._deps",
    }),
    ("math and data", {
        "rewards", "calibration", "neighbours", "stats", "road", "gridworld", "optimum", "equilibrium", "plots",
        "learners.config", "learners.rule", "learners.traces", "learners.trials", "_kernels", "_grid_kernels",
        "_grid_alignment_kernels",
    }),
    ("simulator", {
        "sumo", "sumo.config", "sumo.network", "sumo.process", "sumo.checks", "sumo.highway", "sumo.ring",
        "sumo.measure", "sumo.calibrate", "sumo.neighbours",
    }),
    ("scenario (only data)", {"scenario"}),
    ("trainers", {"learners", "learners.traffic", "learners.grid", "sumo.training", "dynamics", "alignment",
                  "grid_alignment", "env_core"}),
    ("models", {"models.abstract", "models.grid", "models.sumo", "policy"}),
    ("runner", {"experiment", "executors", "results", "study", "estimate"}),
    ("surfaces", {"", "envs", "analyze", "cli"}),
]


def _modules() -> dict[str, Path]:
    found = {}
    for root in ("quicr_traffic", "analysis"):
        for path in (REPO / root).rglob("*.py"):
            name = ".".join(path.relative_to(REPO).with_suffix("").parts)
            found[name.removesuffix(".__init__")] = path
    return found


def _edges() -> dict[str, set[str]]:
    """Module -> the package modules it imports (the hook's rules)."""
    mods = _modules()
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for m, path in mods.items():
        package = m if path.name == "__init__.py" else m.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(parts + ([base] if base else []))
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            else:
                continue
            for target in targets:
                while target and target not in mods:
                    target = target.rpartition(".")[0]
                inside_own_package = m.startswith(target + ".") and mods[target].name == "__init__.py"
                if target and target != m and not inside_own_package:
                    edges[m].add(target)
    return edges


def _layer_of() -> dict[str, int]:
    return {("quicr_traffic." + name).rstrip("."): index for index, (_, names) in enumerate(LAYERS) for name in names}


def test_every_package_module_has_a_layer():
    package = {m for m in _modules() if m.startswith("quicr_traffic")}
    assert package == set(_layer_of()), "give new modules a layer in LAYERS (and remove gone ones)"


def test_the_imports_form_no_circle():
    edges = _edges()
    state: dict[str, int] = {}
    circles = []

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for t in sorted(edges[m]):
            if state.get(t) == 1:
                circles.append(path[path.index(t):] + [t])
            elif t not in state:
                visit(t, path + [t])
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])
    assert circles == []


def test_every_import_runs_down_the_layers():
    layer = _layer_of()
    names = {index: name for index, (name, _) in enumerate(LAYERS)}
    upward = [
        f"{m} ({names[layer[m]]}) imports {t} ({names[layer[t]]})"
        for m, targets in _edges().items() if m in layer
        for t in sorted(targets) if t in layer and layer[t] > layer[m]
    ]
    assert upward == []


def test_the_package_never_imports_the_report():
    assert [(m, t) for m, ts in _edges().items() if m.startswith("quicr_traffic") for t in ts
            if t.startswith("analysis")] == []


@pytest.mark.parametrize("scenario", ["traffic_50", "grid_edge_40", "sumo_ring"])
def test_loading_a_scenario_imports_no_trainer_and_no_simulator(scenario):
    code = (
        "import sys\n"
        "from quicr_traffic.scenario import builtin\n"
        f"builtin({scenario!r})\n"
        "heavy = ('quicr_traffic.learners.traffic', 'quicr_traffic.learners.grid', 'quicr_traffic.sumo.training',\n"
        "         'quicr_traffic.sumo.highway', 'quicr_traffic.experiment', 'numba', 'libsumo', 'traci', 'matplotlib')\n"
        "print(sorted(m for m in sys.modules if m.startswith(heavy)))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
