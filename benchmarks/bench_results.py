"""What writing a study's result files costs: bytes on disk and CPU time, this code against another checkout.

Workload (issue 26): the tables of the Fig. 9 sweep (``traffic_scaling``: 6 driver counts x 4
algorithms x ``--seeds`` seeds x 2,000 episodes), trained once by this checkout and handed,
pickled, to fresh processes of each code. Each measurement is the whole write path of a study
for those tables, in one process and one core: encoding every run's table (CSV text in the old
code, Parquet bytes in the new: the workers' share), saving every run with its sha256 record
(``ResultStore.save``), and assembling the episode table and the summary
(``ResultStore.assemble``); timed by ``time.process_time``, with the folder's bytes counted
afterwards. The summary (``tables.summarize``, the same computation in both codes) is also timed
on its own, and the time without it is given. The codes alternate, ``--repeats`` times; figures are medians.

    python benchmarks/bench_results.py --old /tmp/old46          # 5 seeds: about a minute
    python benchmarks/bench_results.py --old /tmp/old46 --seeds 30
    python benchmarks/bench_results.py --old /tmp/old46 --old /tmp/previous   # two older codes, interleaved

``--old`` is a checkout of the previous code (``git worktree add /tmp/old46 46da02d``); a checkout
from before the Parquet files runs with pyarrow hidden, as the issue measured it (that code also
wrote a Parquet copy when pyarrow was installed).
"""

from __future__ import annotations

import argparse
import os
import pickle
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD = r"""
import dataclasses, os, pickle, shutil, sys, time
from pathlib import Path
from quicr_traffic import results, scenario as sio
from quicr_traffic.results import ResultStore
from quicr_traffic.tasks import TaskResult

# The summary is the same computation in both codes: timed apart.
summary_seconds = 0.0
summarize = results.summarize


def timed_summarize(*args, **kwargs):
    global summary_seconds
    started = time.process_time()
    try:
        return summarize(*args, **kwargs)
    finally:
        summary_seconds += time.process_time() - started


results.summarize = timed_summarize

import pandas as pd
payload, out = Path(sys.argv[1]), Path(sys.argv[2])
seeds, raw = pickle.loads(payload.read_bytes())
# Columns travel as numpy arrays and lists (pandas' text columns would need pyarrow to unpickle).
items = [({run: pd.DataFrame({c: pd.Series(v, dtype=d) for c, (v, d) in cols.items()}) for run, cols in tables.items()},
          provenance, seconds) for tables, provenance, seconds in raw]
s = sio.with_overrides(sio.builtin("traffic_scaling"), seeds=seeds)
new = "files" in {f.name for f in dataclasses.fields(TaskResult)}
if new:
    from quicr_traffic.table_files import table_bytes
shutil.rmtree(out, ignore_errors=True)
started = time.process_time()
with ResultStore(out, s) as store:
    for tables, provenance, seconds in items:
        if new:
            result = TaskResult(tables=tables, files={r: table_bytes(t) for r, t in tables.items()},
                                provenance=provenance, seconds=seconds)
        else:
            result = TaskResult(tables=tables, csv={r: t.to_csv(index=False) for r, t in tables.items()},
                                provenance=provenance, seconds=seconds)
        store.save(result)
    store.assemble()
cpu = time.process_time() - started
size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
print(cpu, size, summary_seconds)
"""


def tables_of(seeds: int) -> list:
    """Every task's tables of the sweep with ``seeds`` seeds, trained by this checkout."""
    from quicr_traffic import scenario as sio
    from quicr_traffic.experiment import execute_task, plan_tasks

    s = sio.with_overrides(sio.builtin("traffic_scaling"), seeds=seeds)
    items = []
    for task in plan_tasks(s, workers=1):
        result = execute_task(task)
        tables = {run: {c: ((t[c].to_numpy() if t[c].dtype.kind in "fiub" else list(t[c])), str(t[c].dtype))
                        for c in t.columns} for run, t in result.tables.items()}
        items.append((tables, result.provenance, result.seconds))
    return items


def measure(code: Path, payload: Path, out: Path, hide_pyarrow: Path | None) -> tuple[float, int, float]:
    path = [str(code)] + ([str(hide_pyarrow)] if hide_pyarrow else [])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path)}
    # cwd: not this checkout, whose quicr_traffic would shadow PYTHONPATH's.
    done = subprocess.run([sys.executable, "-c", CHILD, str(payload), str(out)], env=env, cwd=out.parent,
                          capture_output=True, text=True, check=False)
    if done.returncode:
        raise SystemExit(done.stderr)
    cpu, size, summary = done.stdout.split()
    return float(cpu), int(size), float(summary)


def label(code: Path) -> str:
    """A checkout's short commit (its folder's name if git cannot tell)."""
    done = subprocess.run(["git", "-C", str(code), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                          check=False)
    return done.stdout.strip() or code.name


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", type=Path, required=True, action="append",
                        help="a checkout of previous code (repeat it for several, each interleaved with this one)")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    here = Path(__file__).resolve().parents[1]
    olds = {f"old {label(code)}": code for code in args.old}
    with tempfile.TemporaryDirectory(prefix="bench-results-") as tmp:
        root = Path(tmp)
        hide = root / "no-pyarrow"
        hide.mkdir()
        (hide / "pyarrow.py").write_text("raise ImportError('hidden: the old code as the issue measured it')\n")
        started = time.process_time()
        payload = root / "tables.pickle"
        payload.write_bytes(pickle.dumps((args.seeds, tables_of(args.seeds))))
        print(f"trained the tables of {args.seeds} seeds in {time.process_time() - started:.1f} CPU-s")
        rows: dict[str, list[tuple[float, int, float]]] = {name: [] for name in (*olds, "new")}
        for _ in range(args.repeats):
            for name, code in olds.items():
                # A checkout with Parquet files (quicr_traffic/table_files.py) needs pyarrow; one before them does not.
                parquet = (code / "quicr_traffic" / "table_files.py").exists()
                rows[name].append(measure(code, payload, root / "out", None if parquet else hide))
            rows["new"].append(measure(here, payload, root / "out", None))
    print(f"traffic_scaling, {args.seeds} seeds; write path of the whole study, one process; medians of {args.repeats}")
    print(f"{'code':<12} {'CPU s':>7} {'of it the summary':>18} {'without it':>11} {'MB':>8}")
    medians = {}
    for name, values in rows.items():
        cpu, size, summary = (statistics.median(v[i] for v in values) for i in range(3))
        rest = statistics.median(v[0] - v[2] for v in values)
        medians[name] = (cpu, size, rest)
        print(f"{name:<12} {cpu:>7.2f} {summary:>18.2f} {rest:>11.2f} {size / 1e6:>8.1f}")
    new_cpu, new_size, new_rest = medians["new"]
    for name in olds:
        old_cpu, old_size, old_rest = medians[name]
        print(f"new / {name}: time {new_cpu / old_cpu:.2f} (without the summary {new_rest / old_rest:.2f}), "
              f"bytes {new_size / old_size:.3f}")


if __name__ == "__main__":
    main()
