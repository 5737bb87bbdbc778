"""The whole process against the kernel's own time, on the Fig. 9 sweep (issue 26).

Each measurement is one whole ``quicr-traffic run traffic_scaling --workers 1 --no-plots
--seeds S`` in a fresh process, its training in that process, with the compiled kernel's calls
(``_NumbaTrial.episodes`` and ``finish``) timed from outside. It reports the process's CPU time
(user + system: imports, the kernel's cache loads, tables, result files, summary) and the
kernels' CPU time, and their ratio (issue 26: at most 1.25). CPU time, not wall time, so that
other jobs on a shared machine do not count; with ``--workers 2`` the same work is split over
two processes, each with its own start-up. ``--old PATH`` runs another checkout the same way
(pyarrow hidden, as the issue measured it), interleaved; figures are medians.

    python benchmarks/bench_sweep_share.py --old /tmp/old46            # 5 seeds: about 2 minutes
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import resource, sys, time
from quicr_traffic.learners import traffic

spent = [0.0]


def timed(f):
    def wrapper(*args, **kwargs):
        started = time.process_time()
        try:
            return f(*args, **kwargs)
        finally:
            spent[0] += time.process_time() - started
    return wrapper


traffic._NumbaTrial.episodes = timed(traffic._NumbaTrial.episodes)
traffic._NumbaTrial.finish = timed(traffic._NumbaTrial.finish)
from quicr_traffic import cli

status = cli.main(["run", "traffic_scaling", "--workers", "1", "--no-plots", "--seeds", sys.argv[2], "--out", sys.argv[1]])
usage = resource.getrusage(resource.RUSAGE_SELF)
print(usage.ru_utime + usage.ru_stime, spent[0], status, file=sys.stderr)
"""


def measure(path: str | None, out: Path, seeds: int) -> tuple[float, float]:
    env = {**os.environ, "PYTHONPATH": path} if path else None
    done = subprocess.run([sys.executable, "-c", CHILD, str(out), str(seeds)], env=env, cwd=out.parent,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=False)
    cpu, kernel, status = done.stderr.strip().splitlines()[-1].split()
    if done.returncode or status != "0":
        raise SystemExit(done.stderr)
    return float(cpu), float(kernel)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--old", type=Path, help="a checkout of the previous code, run beside this one")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        root = Path(tmp)
        codes: dict[str, str | None] = {"new": None}
        if args.old:
            hide = root / "no-pyarrow"
            hide.mkdir()
            (hide / "pyarrow.py").write_text("raise ImportError('hidden')\n")
            codes = {"old": f"{args.old.resolve()}{os.pathsep}{hide}", **codes}
        rows: dict[str, list[tuple[float, float]]] = {name: [] for name in codes}
        for _ in range(args.repeats):
            for name, path in codes.items():
                out = root / "out"
                subprocess.run(["rm", "-rf", str(out)], check=True)
                rows[name].append(measure(path, out, args.seeds))
    steps = 4 * args.seeds * 2000 * 8 * sum((40, 100, 200, 300, 400, 500))
    print(f"traffic_scaling, {args.seeds} seeds, one worker, --no-plots ({steps:.3g} agent-steps); "
          f"medians of {args.repeats}")
    print(f"{'code':<5} {'process CPU s':>14} {'kernel CPU s':>13} {'ratio':>6} {'kernel agent-steps/s':>21}")
    for name, values in rows.items():
        cpu = statistics.median(v[0] for v in values)
        kernel = statistics.median(v[1] for v in values)
        ratio = statistics.median(v[0] / v[1] for v in values)
        print(f"{name:<5} {cpu:>14.2f} {kernel:>13.2f} {ratio:>6.2f} {steps / kernel:>21.3e}")


if __name__ == "__main__":
    main()
