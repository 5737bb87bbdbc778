"""Peak memory and time of the exact optimum G* at large driver counts, new DP against the old one.

The old DP (git revision ``--old-rev``, default the parent of the block-wise DP) built the whole
``(n+1) x (n+1)`` candidate table of a road at once; the new one builds it a block of rows at a
time. Each measurement runs in a fresh subprocess and reads its peak resident set (ru_maxrss),
so the figures include Python and numpy (about 40 MB).

    python benchmarks/bench_optimum_memory.py --drivers 5000,10000,20000 --old-max 10000
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CHILD = """
import resource, sys, time
sys.path.insert(0, {path!r})
from {module} import optimal_allocation
from quicr_traffic.road import default_roads
n = {n}
cap, wts = default_roads(n).arrays()
t = time.perf_counter()
opt = optimal_allocation(n, cap, wts)
print(opt.value, time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""


def measure(module: str, path: str, n: int) -> tuple[float, float, float]:
    code = CHILD.format(module=module, path=path, n=n)
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True).stdout
    value, seconds, mb = map(float, out.split())
    return value, seconds, mb


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drivers", default="5000,10000,20000")
    parser.add_argument("--old-max", type=int, default=10000, help="largest n to try with the old DP")
    parser.add_argument("--old-rev", default="9f60319", help="git revision holding the old optimum.py")
    args = parser.parse_args()
    old_source = subprocess.run(["git", "show", f"{args.old_rev}:quicr_traffic/optimum.py"], cwd=REPO,
                                capture_output=True, text=True, check=True).stdout
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "old_optimum.py").write_text(old_source)
        print(f"{'drivers':>8} {'new MB':>8} {'new s':>7} {'old MB':>8} {'old s':>7}  same G*")
        for n in (int(x) for x in args.drivers.split(",")):
            new = measure("quicr_traffic.optimum", str(REPO), n)
            if n <= args.old_max:
                old = measure("old_optimum", tmp, n)
                print(f"{n:>8} {new[2]:>8.0f} {new[1]:>7.2f} {old[2]:>8.0f} {old[1]:>7.2f}  {new[0] == old[0]}")
            else:
                print(f"{n:>8} {new[2]:>8.0f} {new[1]:>7.2f} {'-':>8} {'-':>7}  -")


if __name__ == "__main__":
    main()
