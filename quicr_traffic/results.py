"""The output directory of a study: per-run files written atomically, then tidy tables.

Layout of ``DIR``::

    config.toml            the fully resolved scenario (+ package version, as a comment)
    runs/<run>.csv         one finished run's episode table     } written to a temp file,
    runs/<run>.toml        its provenance (seed, config, versions) } then renamed
    runs/<run>.snapshots.csv  SUMO --snapshots: agents at each decision of chosen episodes
    episodes.csv           every run's episodes, assembled from runs/ (+ .parquet with pyarrow)
    summary.csv            final performance per (model, algorithm, drivers)
    failures.csv           runs that failed twice, with config and traceback (only if any)

A run counts as finished when both of its files exist and its provenance names
the scenario's digest, so rerunning the same command skips it. Everything is
read back as CSV or TOML, never unpickled.
"""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
import tomllib
from collections.abc import Iterable
from datetime import datetime, timezone
from pathlib import Path

import pandas as pd

from quicr_traffic import __version__
from quicr_traffic import scenario as scenario_io
from quicr_traffic.errors import ScenarioError
from quicr_traffic.experiment import RunId, Task, TaskResult, summarize

CONFIG = "config.toml"
RUNS = "runs"
EPISODES = "episodes.csv"
SUMMARY = "summary.csv"
FAILURES = "failures.csv"


@functools.cache
def _umask_mode() -> int:
    # mkstemp creates files 0600; results should get the user's usual permissions.
    # Reading the umask means setting it, so do it once per process, not per file.
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_frame(path: Path, frame: pd.DataFrame) -> None:
    """Write a table as CSV atomically."""
    atomic_write_text(path, frame.to_csv(index=False))


class ResultStore:
    """The output directory of one scenario.

    Args:
        out: the directory.
        s: the resolved scenario.
        force: replace results of a different scenario found in ``out``.
    """

    def __init__(self, out: Path, s: scenario_io.Scenario, *, force: bool = False):
        self.out = Path(out)
        self.scenario = s
        self.force = force
        self.digest = s.digest()

    # ------------------------------------------------------------------ setup

    def prepare(self) -> None:
        """Create the directory, or check that it holds this same scenario.

        Raises:
            ScenarioError: ``out`` holds results of another scenario and ``force`` is off.
        """
        config = self.out / CONFIG
        if config.exists():
            try:
                previous = scenario_io.load(config).digest()
            except ScenarioError as exc:
                if not self.force:
                    raise ScenarioError(
                        f"{self.out}: its {CONFIG} cannot be read ({exc}); use another --out, or --force to replace it"
                    ) from None
                previous = None
            if previous != self.digest:
                if not self.force:
                    raise ScenarioError(
                        f"{self.out}: holds results of a different scenario ({config}); "
                        "use another --out, or --force to replace them"
                    )
                self._clear()
        elif self.out.exists() and any(self.out.iterdir()) and not (self.out / RUNS).is_dir():
            if not self.force:
                raise ScenarioError(f"{self.out}: exists and is not a quicr-traffic results directory; use another --out")
        (self.out / RUNS).mkdir(parents=True, exist_ok=True)
        header = (f"# Resolved scenario, written by quicr-traffic {__version__}.\n"
                  f"# Rerun: quicr-traffic run {config.resolve()}\n")
        atomic_write_text(config, header + scenario_io.to_toml(self.scenario, relative_to=self.out))
        (self.out / FAILURES).unlink(missing_ok=True)

    def _clear(self) -> None:
        shutil.rmtree(self.out / RUNS, ignore_errors=True)
        for name in (CONFIG, EPISODES, SUMMARY, FAILURES, "episodes.parquet"):
            (self.out / name).unlink(missing_ok=True)
        for png in self.out.glob("*.png"):
            png.unlink()

    # ------------------------------------------------------------------ runs

    def finished(self) -> set[RunId]:
        """Runs of this scenario whose files are complete."""
        done = set()
        for meta in (self.out / RUNS).glob("*.toml"):
            try:
                info = tomllib.loads(meta.read_text(encoding="utf-8"))
            except (tomllib.TOMLDecodeError, OSError):
                continue
            if info.get("scenario_digest") != self.digest or not meta.with_suffix(".csv").exists():
                continue
            done.add(RunId(str(info["algorithm"]), int(info["drivers"]), int(info["seed"])))
        return done

    def pending(self) -> set[RunId]:
        """Runs of the scenario not yet finished."""
        s = self.scenario
        every = {
            RunId(a, n, seed)
            for a in s.learning.algorithms
            for n in s.drivers.count
            for seed in range(s.learning.seeds)
        }
        return every - self.finished()

    def save(self, result: TaskResult) -> None:
        """Write each run of a finished task: table first, provenance last (it marks completion)."""
        for run, text in result.csv.items():
            atomic_write_text(self.out / RUNS / f"{run.stem}.csv", text)
            if run in result.snapshots:
                atomic_write_frame(self.out / RUNS / f"{run.stem}.snapshots.csv", result.snapshots[run])
            meta = {
                "run": run.stem,
                "algorithm": run.algorithm,
                "drivers": run.drivers,
                "seed": run.seed,
                "run_seed": self.scenario.learning.seed,
                **result.provenance,
                # A task may batch several runs; each is charged its share of the task's time.
                "seconds": round(result.seconds / len(result.tables), 4),
                "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            }
            lines = [f"{key} = {scenario_io.toml_value(value)}" for key, value in meta.items()]
            lines.append("scenario = '''\n" + scenario_io.to_toml(self.scenario) + "'''")
            atomic_write_text(self.out / RUNS / f"{run.stem}.toml", "\n".join(lines) + "\n")

    def record_failures(self, failures: Iterable[tuple[Task, int, str]]) -> Path | None:
        """Write ``failures.csv`` (one row per failed run); returns its path, or None if nothing failed."""
        rows = []
        for task, attempts, trace in failures:
            for run in task.runs:
                rows.append({
                    "run": run.stem,
                    "algorithm": run.algorithm,
                    "drivers": run.drivers,
                    "seed": run.seed,
                    "attempts": attempts,
                    "error": trace.strip().splitlines()[-1] if trace.strip() else "",
                    "traceback": trace,
                    "scenario": task.scenario_toml,
                })
        if not rows:
            return None
        path = self.out / FAILURES
        atomic_write_frame(path, pd.DataFrame(rows))
        return path

    # ------------------------------------------------------------------ assembly

    def assemble(self) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Build ``episodes.csv`` and ``summary.csv`` from the finished runs' files."""
        # The run files are concatenated as text, in (algorithm, drivers, seed) order, each
        # already in episode order: no float is parsed and formatted again just to copy it.
        runs = sorted(self.finished(), key=lambda r: (r.algorithm, r.drivers, r.seed))
        header = None
        parts = []
        for run in runs:
            text = (self.out / RUNS / f"{run.stem}.csv").read_text(encoding="utf-8")
            first, _, body = text.partition("\n")
            if header is None:
                header = first
                parts.append(first + "\n")
            elif first != header:
                raise ScenarioError(f"{self.out / RUNS / run.stem}.csv: columns differ from the other runs' ({first!r})")
            parts.append(body)
        atomic_write_text(self.out / EPISODES, "".join(parts) if parts else "\n")
        episodes = pd.read_csv(self.out / EPISODES) if parts else pd.DataFrame()
        summary = summarize(episodes) if not episodes.empty else pd.DataFrame()
        atomic_write_frame(self.out / SUMMARY, summary)
        _write_parquet(self.out / "episodes.parquet", episodes)
        return episodes, summary


def read_results(out: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Read ``episodes.csv`` and ``summary.csv`` of a results directory.

    Raises:
        ScenarioError: the directory holds no assembled results.
    """
    out = Path(out)
    episodes_path = out / EPISODES
    if not episodes_path.is_file():
        raise ScenarioError(f"{out}: no {EPISODES} here; is it a quicr-traffic results directory?")
    try:
        episodes = pd.read_csv(episodes_path)
    except pd.errors.EmptyDataError:
        raise ScenarioError(f"{out}: {EPISODES} holds no runs: none finished (see {FAILURES} if it exists)") from None
    summary_path = out / SUMMARY
    summary = pd.read_csv(summary_path) if summary_path.is_file() else summarize(episodes)
    return episodes, summary


def _write_parquet(path: Path, frame: pd.DataFrame) -> None:
    try:
        import pyarrow  # noqa: F401  (optional: Parquet is a convenience beside the CSV)
    except ImportError:
        return
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        frame.to_parquet(tmp, index=False)
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
