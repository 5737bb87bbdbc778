"""SUMO runs on a real Dask cluster: 1 and 2 workers, the per-task overhead, and a projection to 64 workers.

A scheduler and its workers are started as separate processes, exactly as on a cluster::

    dask scheduler --scheduler-file FILE
    dask worker --scheduler-file FILE --nthreads 1 --resources sumo=1      # once per worker

and ``quicr-traffic run SCENARIO --scheduler tcp://…`` submits the study to it, unchanged. For each
worker count the same study runs into a fresh folder (its episode table is compared with a
``--workers 1`` run's, value for value). The per-task overhead is the wall time the study takes beyond its runs' own
compute (read from each run file's ``seconds``), divided by the number of runs and the workers:
``(wall × workers − Σ run seconds) / runs``.

The projection: the 500-driver ``sumo_freeway`` study at its verdict budget (10 seeds × 2,000
episodes × 5 learners × 2 reward sources = 100 runs), from a measured 500-driver episode time
(``--probe-episodes`` episodes of one run at 500 drivers), as ``ceil(100 / 64)`` waves of one run each
plus the measured per-task overhead: runs are the unit of work, so 64 workers cannot use more than
one wave's parallelism per run.

    python benchmarks/bench_dask_sumo.py [--runs 4] [--episodes 20] [--probe-episodes 3]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import pandas as pd

SCENARIO = "sumo_freeway"


def _run(args: list[str], cwd: Path) -> float:
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "quicr_traffic.cli", "run", *args], cwd=cwd,
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"quicr-traffic run failed:\n{done.stderr}")
    return time.perf_counter() - started


def _run_seconds(folder: Path) -> float:
    """The compute seconds every run file records, summed."""
    return sum(float(tomllib.loads(meta.read_text())["seconds"]) for meta in (folder / "runs").glob("*.toml"))


def _scenario(folder: Path, name: str, *, drop: tuple[str, ...]) -> Path:
    """``sumo_freeway`` as a file without the keys ``drop`` (their defaults apply)."""
    shown = subprocess.run([sys.executable, "-m", "quicr_traffic.cli", "scenarios", "--show", SCENARIO],
                           capture_output=True, text=True, check=True).stdout
    path = folder / f"{name}.toml"
    path.write_text("\n".join(line for line in shown.splitlines() if not line.startswith(drop)) + "\n")
    return path


def _cluster(folder: Path, workers: int) -> tuple[list[subprocess.Popen], str]:
    dask = Path(sys.executable).with_name("dask")
    file = folder / f"scheduler-{workers}.json"
    procs = [subprocess.Popen([str(dask), "scheduler", "--scheduler-file", str(file), "--no-dashboard",
                               "--host", "127.0.0.1"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    for _ in range(100):
        if file.exists() and file.stat().st_size:
            break
        time.sleep(0.2)
    address = json.loads(file.read_text())["address"]
    for _ in range(workers):
        procs.append(subprocess.Popen([str(dask), "worker", "--scheduler-file", str(file), "--nthreads", "1",
                                       "--resources", "sumo=1", "--no-dashboard", "--nworkers", "1"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    from distributed import Client

    with Client(address, timeout=30) as client:
        client.wait_for_workers(workers, timeout=60)
    return procs, address


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=4, help="seeds of one learner: the study's runs")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--probe-episodes", type=int, default=3, help="500-driver episodes timed for the projection")
    args = parser.parse_args()
    study = ["study.toml", "--rewards", "model", "--algorithms", "quicr", "--seeds", str(args.runs),
             "--episodes", str(args.episodes), "--no-plots", "--yes"]
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-dask-sumo-") as tmp:
        folder = Path(tmp)
        # The model optimum as the normaliser: the best-measured search would run once per worker
        # process and be counted as overhead.
        _scenario(folder, "study", drop=("normaliser =",))
        reference = folder / "local"
        wall = _run([*study, "--workers", "1", "--out", str(reference)], folder)
        rows.append({"executor": "in-process", "workers": 1, "wall_s": wall, "run_s": _run_seconds(reference)})
        for workers in (1, 2):
            procs, address = _cluster(folder, workers)
            try:
                out = folder / f"dask{workers}"
                wall = _run([*study, "--scheduler", address, "--out", str(out)], folder)
            finally:
                for p in reversed(procs):
                    p.terminate()
                for p in procs:
                    p.wait(timeout=30)
            same = pd.read_parquet(out / "episodes.parquet").equals(pd.read_parquet(reference / "episodes.parquet"))
            rows.append({"executor": "dask cluster", "workers": workers, "wall_s": wall,
                         "run_s": _run_seconds(out), "same_table": same})
        probe = folder / "probe"
        started = time.perf_counter()
        # No 500-driver calibration exists: the utility (read only for the model optimum the scores
        # are divided by) is the formula there; the rewards are SUMO's.
        probe_file = _scenario(folder, "probe500", drop=("utility =", "calibration =", "normaliser ="))
        _run([str(probe_file), "--rewards", "measured", "--drivers", "500", "--algorithms", "quicr", "--seeds", "1",
              "--episodes", str(args.probe_episodes), "--workers", "1", "--no-plots", "--yes", "--out", str(probe)],
             folder)
        probe_wall = time.perf_counter() - started
        probe_run = _run_seconds(probe)
    table = pd.DataFrame(rows)
    table["overhead_per_task_s"] = (table["wall_s"] * table["workers"] - table["run_s"]) / args.runs
    print(table.round(2).to_string(index=False))
    episode = probe_run / args.probe_episodes
    overhead = float(table[table["executor"] == "dask cluster"]["overhead_per_task_s"].median())
    run_hours = episode * 2000 / 3600
    waves = math.ceil(100 / 64)
    print(f"500-driver measured-reward QUICR episode: {episode:.1f} s (probe of {args.probe_episodes} episodes, "
          f"{probe_wall:.0f} s wall with start-up)")
    print(f"projected 500-driver study (100 runs x 2,000 episodes): one run {run_hours:.1f} h; "
          f"2 cores {100 * run_hours / 2:.0f} h; 64 workers {waves} waves = {waves * run_hours + overhead / 3600:.1f} h "
          f"(the runs, not the workers, bound it)")


if __name__ == "__main__":
    main()
