"""What one bootstrap interval costs: ``stats.bootstrap_ci`` against ``scipy.stats.bootstrap`` (percentile).

Workload: the report's paired comparisons draw a 95 % percentile bootstrap interval of a mean over
seeds some 10,000 times per build (about 8,700 in the quick grid-world section alone). Both codes
run side by side in one process, interleaved over ``--repeats`` repetitions of ``--calls`` calls each,
at each ``--seeds`` sample size; figures are medians of the milliseconds per call (CPU time,
``time.process_time``). Before timing, both intervals are compared bit for bit on every sample.

    python benchmarks/bench_stats.py                       # about 15 CPU-seconds
    python benchmarks/bench_stats.py --seeds 3,10,30 --repeats 9
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy import stats as scipy_stats

from quicr_traffic.stats import bootstrap_ci


def scipy_interval(x: np.ndarray) -> tuple[float, float]:
    """SciPy's percentile bootstrap with the package's defaults (10,000 resamples, generator seeded 0)."""
    ci = scipy_stats.bootstrap((x,), lambda r, axis=-1: np.mean(r, axis=axis), method="percentile",
                               n_resamples=10_000, vectorized=True, rng=np.random.default_rng(0)).confidence_interval
    return float(ci.low), float(ci.high)


def per_call_ms(f, samples: list[np.ndarray]) -> float:
    started = time.process_time()
    for x in samples:
        f(x)
    return (time.process_time() - started) / len(samples) * 1e3


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="3,10,30", help="sample sizes, comma-separated")
    parser.add_argument("--calls", type=int, default=200, help="calls per repetition")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repetitions")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(1)
    print("seeds | scipy (ms/call) | bootstrap_ci (ms/call) | ratio | identical")
    for n in (int(v) for v in args.seeds.split(",")):
        samples = [rng.normal(size=n) for _ in range(args.calls)]
        identical = all(bootstrap_ci(x) == scipy_interval(x) for x in samples)
        theirs, ours = [], []
        for _ in range(args.repeats):
            theirs.append(per_call_ms(scipy_interval, samples))
            ours.append(per_call_ms(bootstrap_ci, samples))
        a, b = statistics.median(theirs), statistics.median(ours)
        print(f"{n} | {a:.3f} | {b:.3f} | {a / b:.2f} | {identical}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
