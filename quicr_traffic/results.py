"""The output directory of a study: per-run files written atomically, then tidy tables.

Layout of ``DIR``::

    .quicr-traffic         marks a folder this tool wrote (only such a folder may be --force'd)
    .quicr-traffic.lock    held (flock) by the one run writing here
    config.toml            the fully resolved scenario (+ package version, as a comment)
    runs/<run>.parquet     one finished run's episode table     } fsync'ed temp files,
                           (<run> = ALG-nDRIVERS-sSEED; a swept study adds its axes'
                           values before the seed: quicr-n50-eps0.1-alpha0.5-T8-s3)
    runs/<run>.toml        its provenance and its file's record } then renamed
    runs/<run>.snapshots.csv  SUMO --snapshots: agents at each decision of chosen episodes
    runs/<run>.q.npz       --save-q: the run's final Q-tables as a policy file (quicr_traffic.policy)
    snapshots/<run>-e<E>.png  their pictures
    episodes.parquet       every run's episodes, assembled from runs/ (pandas.read_parquet opens it)
    episodes.csv           the same table as CSV, only on request (run --csv, export)
    summary.csv            final performance per (model, algorithm, drivers, swept axes)
    failures.csv           runs that failed twice, with config and traceback (only if any)

Tables are Parquet files (:mod:`quicr_traffic.table_files`); a run's CSV of an earlier
version is recomputed, and a folder's ``episodes.csv`` of an earlier version is still read.
A run counts as finished when its provenance names the scenario's digest and its
file matches the size, row count and sha256 recorded there, the record's ``binding``
(a sha256 of the run's name, the digest and the file) and the identity columns inside
the file (algorithm, drivers, axes, seed); a run that fails this check is recomputed.
Files are opened only if they are regular files inside the folder (no link is followed,
no FIFO or device read), and at most their recorded size is read; a lock file, a
``runs/`` or a ``snapshots/`` that is a link refuses the folder. Every run also records a *fingerprint*: the digest, a sha256 of each
input file (``Scenario.input_paths``), and the package and SUMO versions. Runs with
another fingerprint are refused like another scenario, so edited inputs never mix
old and new numbers in one table. Everything is read back as Parquet, CSV or TOML, never unpickled.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import stat
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import pandas as pd

from quicr_traffic import __version__
from quicr_traffic import scenario as scenario_io
from quicr_traffic.errors import OutputError, ScenarioError
from quicr_traffic.experiment import planned_runs, rows_per_run
from quicr_traffic.safe_io import (
    UnsafeFileError,
    is_link_or_not_folder,
    is_regular,
    open_regular,
    read_regular,
    temporary_name,
)
from quicr_traffic.table_files import concat_arrow, csv_text, read_arrow, read_bytes, row_count, write_arrow
from quicr_traffic.tables import AXES, AXIS_TAGS, EPISODE_COLUMNS, summarize
from quicr_traffic.tasks import RunId, Task, TaskResult

MARKER = ".quicr-traffic"
LOCK = ".quicr-traffic.lock"
CONFIG = "config.toml"
RUNS = "runs"
EPISODES = "episodes.parquet"
#: The episode table as CSV, written only on request (``run --csv``, ``export``); earlier versions' table.
EPISODES_CSV = "episodes.csv"
#: The suffix of a run's table file (and of the record's ``format``).
RUN_TABLE = ".parquet"
SUMMARY = "summary.csv"
FAILURES = "failures.csv"
#: Every top-level file this tool writes; --force deletes these and nothing else.
#: The standard figures a study draws (plots.standard_figures), PNG and SVG.
FIGURES = tuple(f"{name}.{ext}" for name in ("learning_curves", "scaling", "measured_curves", "sweep")
                for ext in ("png", "svg"))
OWN_FILES = (CONFIG, EPISODES, EPISODES_CSV, SUMMARY, FAILURES, *FIGURES)
#: A run stem (``RunId.stem``): algorithm, drivers, the swept axes' values (a float's repr), seed.
_AXIS_VALUE = {"epsilon": r"[0-9.]+(?:e-?[0-9]+)?", "alpha": r"[0-9.]+(?:e-?[0-9]+)?", "horizon": r"[0-9]+"}
_STEM = (r"(?P<algorithm>[a-z_]+)-n(?P<drivers>[0-9]+)"
         + "".join(f"(?:-{AXIS_TAGS[axis]}(?P<{axis}>{_AXIS_VALUE[axis]}))?" for axis in AXES)
         + r"-s(?P<seed>[0-9]+)")
_RUN_FILE = re.compile(rf"^{_STEM}\.(parquet|csv|toml|snapshots\.csv|q\.npz)$")
#: Snapshot pictures (``snapshots/``), written by plots.snapshot_figures.
_SNAPSHOT_FILE = re.compile(rf"^{_STEM}-e[0-9]+\.(png|svg)$")
#: Temporary files of atomic_write_text: ``.<name>.<random>.tmp``.
_TEMP_FILE = re.compile(r"^\..+\.[A-Za-z0-9_]+\.tmp$")
#: The first line of every config.toml this tool writes (how a folder from before the marker is told apart).
CONFIG_HEADER = "# Resolved scenario, written by quicr-traffic "
#: The most bytes a config.toml or a run record may hold (a scenario is a few kB; its name is bounded).
TEXT_LIMIT = 16 * 2**20
#: Subfolders this tool writes into: each must be a plain folder inside the results folder, never a link.
SUBFOLDERS = (RUNS, "snapshots")


@functools.cache
def _umask_mode() -> int:
    # Temporary files are created 0600; results should get the user's usual permissions.
    # Reading the umask means setting it, so do it once per process, not per file.
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through an fsync'ed temporary file and a rename.

    Raises:
        OutputError: the folder cannot be written (read-only, disk full, file too large).
    """
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: Path, data: bytes | None, *, write=None) -> None:
    """Write ``data`` (or what ``write(handle)`` writes) to ``path`` through an fsync'ed temporary file and a rename.

    Raises:
        OutputError: the folder cannot be written (read-only, disk full, file too large).
    """
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = temporary_name(path)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "wb") as handle:
            if write is None:
                handle.write(data)
            else:
                write(handle)
            handle.flush()
            # Without it a power cut after the rename can leave a renamed but empty file.
            os.fsync(handle.fileno())
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
    except OSError as exc:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    except BaseException:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_frame(path: Path, frame: pd.DataFrame) -> None:
    """Write a table as CSV atomically."""
    atomic_write_text(path, csv_text(frame))


# --------------------------------------------------------------------------- fingerprint


@dataclass(frozen=True)
class Fingerprint:
    """What a run's numbers depend on, beyond its seed.

    Attributes:
        digest: the resolved scenario's digest.
        inputs: ``path=sha256`` of each file of ``Scenario.input_paths()``.
        package_version: quicr-traffic's version.
        sumo_version: libsumo's distribution version for SUMO scenarios, ``not used`` otherwise.
    """

    digest: str
    inputs: tuple[str, ...]
    package_version: str
    sumo_version: str

    @property
    def contents(self) -> tuple[str, ...]:
        """The inputs' sha256s, in order: what the numbers depend on, wherever the files are."""
        return _contents(self.inputs)

    @property
    def key(self) -> str:
        """A short hash of all of it but the inputs' locations (a moved checkout keeps its results)."""
        text = "\n".join((self.digest, *self.contents, self.package_version, self.sumo_version))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def same_inputs(self, inputs: tuple[str, ...], package_version: str, sumo_version: str) -> bool:
        """Whether a record's ``inputs``/versions are these, up to where the input files are.

        The check of a results folder: its records' scenario digests were matched
        already, and records written before the key ignored locations hold keys of
        their absolute paths, so contents are compared, not keys.
        """
        return (_contents(inputs) == self.contents and package_version == self.package_version
                and sumo_version == self.sumo_version)


def _contents(inputs: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(item.rsplit("=", 1)[1] for item in inputs)


def fingerprint(s: scenario_io.Scenario) -> Fingerprint:
    """The fingerprint of a scenario's runs (hashes its input files)."""
    inputs = []
    for path in s.input_paths():
        try:
            inputs.append(f"{path}={_file_sha256(path)}")
        except OSError as exc:
            raise ScenarioError(f"{path}: cannot read input file ({exc.strerror or exc})") from None
    return Fingerprint(s.run_digest(), tuple(inputs), __version__, s.plugin.simulator_version())


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open_regular(path, follow=True) as handle:  # a FIFO or a device is refused, not read forever
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# --------------------------------------------------------------------------- the store


class ResultStore:
    """The output directory of one scenario; a context manager holding its lock.

    Args:
        out: the directory.
        s: the resolved scenario.
        force: replace results of a different scenario (or other inputs) found in ``out``.
    """

    def __init__(self, out: Path, s: scenario_io.Scenario, *, force: bool = False):
        self.out = Path(out)
        self.scenario = s
        self.force = force
        self.digest = s.run_digest()
        self.study_digest = s.study_digest()
        self.fingerprint = fingerprint(s)
        #: Runs found damaged by the last scan, with the reason (they are recomputed).
        self.damaged: dict[RunId, str] = {}
        self._lock_fd: int | None = None
        self._done: dict[RunId, str] | None = None  # run -> sha256 of its table file
        self._sizes: dict[RunId, int] = {}  # run -> bytes of its table file
        self._records: dict[RunId, dict] = {}
        self._scenario_toml: str | None = None  # every record's copy of the scenario, made once

    # ------------------------------------------------------------------ setup

    def __enter__(self) -> ResultStore:
        self.prepare()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def prepare(self) -> None:
        """Create or check the directory, take its lock, and clean up after a killed run.

        Raises:
            ScenarioError: ``out`` holds results of another scenario or other inputs and
                ``force`` is off.
            OutputError: ``out`` is not this tool's folder, another run holds it, or it
                cannot be written.
        """
        try:
            if self.out.exists() and not self.out.is_dir():
                raise OutputError(f"{self.out}: exists and is not a folder; use another --out")
            if self.out.is_dir() and any(self.out.iterdir()) and not self._ours():
                raise OutputError(
                    f"{self.out}: exists and is not a quicr-traffic results directory (no {MARKER} marker); "
                    "use another --out (--force replaces only quicr-traffic's own folders)"
                )
            self._check_subfolders()
        except OSError as exc:  # a name too long, a folder that cannot be listed
            raise OutputError(f"{self.out}: cannot use it as the results folder ({exc.strerror or exc})") from None
        created = _make_folder(self.out)
        try:
            self._lock()
        except BaseException:
            _remove_created(created, self.out)
            raise
        try:
            self._remove_stale_temp_files()
            self._check_config()
            (self.out / RUNS).mkdir(exist_ok=True)
            self._scan()
            self._check_fingerprints()
            self._check_shorter()
            self._sign_lock()
            atomic_write_text(self.out / MARKER, f"quicr-traffic {__version__} results folder\n")
            header = (f"# Resolved scenario, written by quicr-traffic {__version__}.\n"
                      f"# Rerun (resumes this folder): quicr-traffic run {(self.out / CONFIG).resolve()} "
                      f"--out {self.out.resolve()}\n")
            atomic_write_text(self.out / CONFIG, header + scenario_io.to_toml(self.scenario, relative_to=self.out))
            (self.out / FAILURES).unlink(missing_ok=True)
        except OSError as exc:
            self.close()
            _remove_created(created, self.out)
            raise OutputError(f"{self.out}: cannot write ({exc.strerror or exc})") from None
        except BaseException:
            self.close()
            _remove_created(created, self.out)
            raise

    def close(self) -> None:
        """Release the lock (idempotent)."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # closing the descriptor releases the flock
            self._lock_fd = None

    def _ours(self) -> bool:
        if is_regular(self.out / MARKER, follow=False):
            return True
        # A results folder of quicr-traffic 0.1 before the marker existed: runs/, and a config.toml
        # that this tool wrote (its header line) and that reads as a scenario. A user's folder with
        # a runs/ and a config.toml of their own (even an empty one, which loads as the defaults) is not.
        if not (self.out / RUNS).is_dir() or (self.out / RUNS).is_symlink():
            return False
        try:
            text = read_regular(self.out / CONFIG, limit=TEXT_LIMIT).decode("utf-8")
        except (OSError, UnicodeDecodeError):
            return False
        if not text.startswith(CONFIG_HEADER):
            return False
        try:
            scenario_io.loads(text, source=self.out / CONFIG)
        except ScenarioError:
            return False
        return True

    def _check_subfolders(self) -> None:
        # A runs/ that links elsewhere would have this tool overwrite (or, with --force, delete)
        # the files of the folder it points to.
        for name in SUBFOLDERS:
            path = self.out / name
            if is_link_or_not_folder(path):
                what = "a symbolic link" if path.is_symlink() else "not a folder"
                raise OutputError(f"{path}: is {what}; a results folder's {name}/ must be a plain folder inside it; "
                                  "use another --out")

    def _lock(self) -> None:
        # fcntl, not a lock-file package: flock is released by the kernel when the holder dies
        # (even by SIGKILL), so a killed run never leaves a stale lock behind. POSIX only.
        try:
            import fcntl
        except ImportError:
            raise OutputError(f"{self.out}: locking the results folder needs a POSIX system (fcntl)") from None

        path = self.out / LOCK
        # O_NOFOLLOW and the checks below: a lock file that is a link (or a second name of a user's
        # file) would have the pid written into, and the file truncated, wherever it points.
        flags = os.O_RDWR | os.O_CREAT | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
        try:
            fd = os.open(path, flags, 0o666)
        except OSError as exc:
            reason = "it is a symbolic link" if path.is_symlink() else (exc.strerror or str(exc))
            raise OutputError(f"{path}: cannot use it as the folder's lock file ({reason}); "
                              "remove it or use another --out") from None
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_nlink != 1:
            os.close(fd)
            reason = "not a regular file" if not stat.S_ISREG(info.st_mode) else "a file with other names (a hard link)"
            raise OutputError(f"{path}: is {reason}, not this tool's lock file; remove it or use another --out")
        os.set_blocking(fd, True)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise OutputError(
                f"{self.out}: another quicr-traffic run (pid {holder}) is writing here; "
                "wait for it to finish or use another --out"
            ) from None
        self._lock_fd = fd

    def _sign_lock(self) -> None:
        # The pid goes in only once the folder is accepted: a refused run leaves the lock file as it was.
        os.ftruncate(self._lock_fd, 0)
        os.pwrite(self._lock_fd, str(os.getpid()).encode(), 0)

    def _remove_stale_temp_files(self) -> None:
        # Under the lock no other writer exists, so any temp file is a leftover of a killed run.
        for folder in (self.out, self.out / RUNS):
            if folder.is_dir():
                for path in folder.iterdir():
                    if _TEMP_FILE.match(path.name) and path.is_file():
                        path.unlink(missing_ok=True)

    def _check_config(self) -> None:
        config = self.out / CONFIG
        if not config.exists() and not config.is_symlink():
            return
        try:
            try:
                text = read_regular(config, limit=TEXT_LIMIT).decode("utf-8")
            except (OSError, UnicodeDecodeError) as exc:
                raise ScenarioError(str(exc) if isinstance(exc, UnsafeFileError) else f"{type(exc).__name__}") from None
            previous = scenario_io.loads(text, source=config).study_digest()
        except ScenarioError as exc:
            if not self.force:
                raise ScenarioError(
                    f"{self.out}: its {CONFIG} cannot be read ({exc}); use another --out, or --force to replace it"
                ) from None
            previous = None
        if previous != self.study_digest:
            if not self.force:
                raise ScenarioError(
                    f"{self.out}: holds results of a different scenario ({config}); "
                    "use another --out, or --force to replace them"
                )
            self._clear()

    def _check_shorter(self) -> None:
        # Fewer episodes than the finished runs hold would recompute them shorter and drop the
        # folder's longer study from its tables: a new study, not an extension.
        if self._shorter and not self.force:
            raise ScenarioError(
                f"{self.out}: holds {len(self._shorter)} finished runs of up to {max(self._shorter)} rows; this study "
                f"makes {expected_rows(self.scenario)} per run and would replace them; use another --out (or "
                "another name), or --force to replace them"
            )

    def _check_fingerprints(self) -> None:
        others = {info["fingerprint_detail"] for info in self._records.values()
                  if not self.fingerprint.same_inputs(*info["fingerprint_detail"])}
        if not others:
            return
        if not self.force:
            raise ScenarioError(
                f"{self.out}: its runs were computed from other inputs ({_difference(others, self.fingerprint)}); "
                "use another --out, or --force to replace them"
            )
        self._clear()
        (self.out / RUNS).mkdir(exist_ok=True)
        self._scan()

    def _clear(self) -> None:
        runs = self.out / RUNS
        if runs.is_dir():
            for path in runs.iterdir():
                if _RUN_FILE.match(path.name) or _TEMP_FILE.match(path.name):
                    path.unlink(missing_ok=True)
            try:
                runs.rmdir()
            except OSError:  # the user keeps something of theirs in runs/: leave it
                pass
        snapshots = self.out / "snapshots"
        if snapshots.is_dir():
            for path in snapshots.iterdir():
                if _SNAPSHOT_FILE.match(path.name):
                    path.unlink(missing_ok=True)
            try:
                snapshots.rmdir()
            except OSError:  # something of the user's is in there: leave it
                pass
        for name in OWN_FILES:
            (self.out / name).unlink(missing_ok=True)
        self._done = {}
        self._records = {}
        self._sizes = {}

    # ------------------------------------------------------------------ runs

    def _scan(self) -> None:
        """Read every run record, verify its table file, and sort runs into done and damaged."""
        self._done, self.damaged, self._records, self._sizes = {}, {}, {}, {}
        self._shorter: list[int] = []  # rows of finished runs that this study would cut short
        planned = self.planned()
        episodes = expected_rows(self.scenario)
        for meta in sorted((self.out / RUNS).glob("*.toml")):
            name = _RUN_FILE.match(meta.name)
            if name is None:
                continue
            run = run_of(name)
            try:
                info = tomllib.loads(read_regular(meta, limit=TEXT_LIMIT).decode("utf-8"))
            except UnsafeFileError as exc:
                self.damaged[run] = f"{meta.name} cannot be read ({str(exc).rpartition(': ')[2]})"
                continue
            except (tomllib.TOMLDecodeError, OSError, UnicodeDecodeError, RecursionError) as exc:
                self.damaged[run] = f"{meta.name} cannot be read ({type(exc).__name__})"
                continue
            if info.get("scenario_digest") != self.digest:
                if info.get("study_digest") == self.study_digest:  # the same study, with other episodes
                    rows = info.get("rows")
                    if isinstance(rows, int) and rows > episodes:
                        self._shorter.append(rows)
                    if run in planned:
                        self.damaged[run] = f"computed with {rows} rows, the study now makes {episodes} per run"
                continue  # another scenario's run (kept only until --force clears it)
            problem = _check_record(info, run, episodes)
            if problem is None:
                problem = _check_table(meta.with_suffix(RUN_TABLE), info, run, self.digest)
            if problem is not None:
                self.damaged[run] = problem
                continue
            self._done[run] = info["sha256"]
            self._sizes[run] = info["bytes"]
            self._records[run] = {
                "fingerprint": info["fingerprint"],
                "fingerprint_detail": (tuple(info["inputs"]), info["package_version"], info["fingerprint_sumo"]),
            }

    def finished(self) -> set[RunId]:
        """Runs of this scenario whose files are complete and match their records."""
        if self._done is None:
            self._scan()
        return set(self._done)

    def pending(self) -> set[RunId]:
        """Runs of the scenario not yet finished (damaged ones included)."""
        return self.planned() - self.finished()

    def planned(self) -> set[RunId]:
        """Every run of the scenario."""
        return planned_runs(self.scenario)

    def save(self, result: TaskResult) -> None:
        """Write each run of a finished task: table first, provenance last (it marks completion)."""
        if self._done is None:
            self._scan()
        fp = self.fingerprint
        for run, data in result.files.items():
            atomic_write_bytes(self.out / RUNS / f"{run.stem}{RUN_TABLE}", data)
            (self.out / RUNS / f"{run.stem}.csv").unlink(missing_ok=True)  # an earlier version's, now replaced
            if run in result.snapshots:
                atomic_write_frame(self.out / RUNS / f"{run.stem}.snapshots.csv", result.snapshots[run])
            if run in result.q:
                self._save_policy(run, result.q[run])
            sha = hashlib.sha256(data).hexdigest()
            meta = {
                "run": run.stem,
                "algorithm": run.algorithm,
                "drivers": run.drivers,
                **dict(run.point),
                "seed": run.seed,
                "run_seed": self.scenario.learning.seed,
                **({"point_seed": self.scenario.at(run.point).learning.seed} if run.point else {}),
                "rows": len(result.tables[run]),
                "format": "parquet",
                "sha256": sha,
                "bytes": len(data),
                "binding": binding(run, self.digest, data),
                "fingerprint": fp.key,
                "inputs": list(fp.inputs),
                "fingerprint_sumo": fp.sumo_version,
                **result.provenance,
                # A task may batch several runs; each is charged its share of the task's time.
                "seconds": round(result.seconds / len(result.tables), 4),
                "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            }
            lines = [f"{key} = {scenario_io.toml_value(value)}" for key, value in meta.items()]
            if self._scenario_toml is None:
                self._scenario_toml = scenario_io.to_toml(self.scenario)
            lines.append("scenario = '''\n" + self._scenario_toml + "'''")
            atomic_write_text(self.out / RUNS / f"{run.stem}.toml", "\n".join(lines) + "\n")
            self._done[run] = sha
            self._sizes[run] = len(data)
            self.damaged.pop(run, None)

    def _save_policy(self, run: RunId, q) -> None:
        """Write ``runs/<run>.q.npz`` through an fsync'ed temporary file and a rename, like every run file."""
        from quicr_traffic.policy import Policy, write_policy

        point = self.scenario.at(run.point)
        policy = Policy(q=q, algorithm=run.algorithm, problem=point.problem(run.drivers), meta={
            "scenario": self.scenario.name, "run_seed": point.learning.seed, "trial": run.seed,
            "episodes": self.scenario.learning.episodes, **dict(run.point),
        })
        final = self.out / RUNS / f"{run.stem}.q.npz"
        tmp = temporary_name(final)
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "wb") as handle:
                write_policy(handle, policy)
                handle.flush()
                os.fsync(handle.fileno())
            os.chmod(tmp, _umask_mode())
            os.replace(tmp, final)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def remove_figures(self) -> list[Path]:
        """Delete the standard figures (when the tables changed and they were not redrawn)."""
        removed = [self.out / name for name in FIGURES if (self.out / name).exists()]
        for path in removed:
            path.unlink(missing_ok=True)
        return removed

    def record_failures(self, failures: Iterable[tuple[Task, int, str]]) -> Path | None:
        """Write ``failures.csv`` (one row per failed run); returns its path, or None if nothing failed."""
        rows = []
        for task, attempts, trace in failures:
            for run in task.runs:
                rows.append({
                    "run": run.stem,
                    "algorithm": run.algorithm,
                    "drivers": run.drivers,
                    **dict(run.point),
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
        """Build ``episodes.parquet`` and ``summary.csv`` from the finished runs' files.

        Both tables are built in memory first and only then replace the old files, so a
        failure leaves the previous tables as they were. An ``episodes.csv`` of an earlier
        assembly is removed (it would be stale; :func:`export_csv` writes it again).
        """
        # The run files' Arrow tables are concatenated in (algorithm, drivers, point, seed) order, each
        # already in episode order, and written once; pandas converts the whole table once.
        # Only this scenario's runs: a folder extended and then cut back keeps the others on disk.
        runs = sorted(self.finished() & self.planned(), key=lambda r: (r.algorithm, r.drivers, r.point, r.seed))
        tables = []
        for run in runs:
            path = self.out / RUNS / f"{run.stem}{RUN_TABLE}"
            try:
                data = read_regular(path, limit=self._sizes[run])
            except OSError as exc:
                raise OutputError(f"{path}: changed while this run held the folder's lock ({exc}); "
                                  "rerun to recompute it") from None
            if hashlib.sha256(data).hexdigest() != self._done[run]:
                raise OutputError(f"{path}: changed while this run held the folder's lock; rerun to recompute it")
            table = read_arrow(data)
            if tables and table.schema.names != tables[0].schema.names:
                raise ScenarioError(f"{path}: columns differ from the other runs' ({','.join(table.schema.names)!r})")
            tables.append(table)
        try:
            whole = concat_arrow(tables)
        except ValueError as exc:
            raise ScenarioError(f"{self.out / RUNS}: the runs' column types differ ({exc})") from None
        episodes = whole.to_pandas() if tables else pd.DataFrame()
        summary = summarize(episodes) if not episodes.empty else pd.DataFrame()
        summary_text = summary.to_csv(index=False)
        atomic_write_bytes(self.out / EPISODES, None, write=lambda handle: write_arrow(whole, handle))
        atomic_write_text(self.out / SUMMARY, summary_text)
        (self.out / EPISODES_CSV).unlink(missing_ok=True)
        return episodes, summary


def _check_record(info: dict, run: RunId, episodes: int) -> str | None:
    """Why a run's provenance cannot be trusted, or None."""
    expected = {"algorithm": str, "drivers": int, "seed": int, "rows": int, "sha256": str, "bytes": int,
                "binding": str, "fingerprint": str, "inputs": list, "package_version": str, "fingerprint_sumo": str}
    for key, kind in expected.items():
        value = info.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            return f"{run.stem}.toml: {key} = {value!r} is not valid"
    named = RunId(info["algorithm"], info["drivers"], info["seed"], tuple((axis, info.get(axis)) for axis, _ in run.point))
    if named != run:
        return f"{run.stem}.toml: names another run ({named.stem})"
    if info["rows"] != episodes:
        return f"{run.stem}.toml: records {info['rows']} rows, the scenario makes {episodes} per run"
    return None


def run_of(name: re.Match) -> RunId:
    """The run a file name (a match of the run-file pattern) names."""
    point = tuple((axis, (int if axis == "horizon" else float)(name[axis])) for axis in AXES if name[axis] is not None)
    return RunId(name["algorithm"], int(name["drivers"]), int(name["seed"]), point)


def expected_rows(s: scenario_io.Scenario) -> int:
    """Rows of one run's table: its episodes, plus its greedy evaluation episodes if any."""
    return rows_per_run(s)


def binding(run: RunId, digest: str, data: bytes) -> str:
    """The sha256 that binds a run's file to its identity: the run's name and scenario digest, then the bytes.

    A file copied under another run's name, with its record's run and seed lines edited and
    its ``sha256`` left valid, fails this (and the identity columns inside the file).
    """
    return hashlib.sha256(f"{run.stem}\n{digest}\n".encode() + data).hexdigest()


def _check_table(path: Path, info: dict, run: RunId, digest: str) -> str | None:
    """Why a run's table file does not match its record (and the record its run), or None.

    The file is opened only if it is a regular file inside ``runs/`` (a link, a FIFO or a
    device is damage), and at most the recorded size is read.
    """
    if info.get("format") != "parquet":
        return f"{path.with_suffix('.csv').name} is the CSV of an earlier version"
    try:
        data = read_regular(path, limit=info["bytes"])
    except UnsafeFileError as exc:
        return f"{path.name} {str(exc).rpartition(': ')[2]}"
    except OSError as exc:
        return f"{path.name} cannot be read ({exc.strerror or exc})"
    if len(data) != info["bytes"]:
        return f"{path.name} holds {len(data)} bytes, its record says {info['bytes']}"
    if hashlib.sha256(data).hexdigest() != info["sha256"]:
        return f"{path.name} does not match its record (sha256 differs)"
    if binding(run, digest, data) != info["binding"]:
        return f"{path.name}: its record was written for another run or scenario (binding differs)"
    try:
        rows = row_count(data)
    except ValueError:
        return f"{path.name} is not a readable table"
    if rows != info["rows"]:
        return f"{path.name} holds {rows} rows, its record says {info['rows']}"
    return _check_identity(path, data, run)


def _check_identity(path: Path, data: bytes, run: RunId) -> str | None:
    """Why the identity columns inside a run's file (algorithm, drivers, axes, seed) name another run, or None."""
    wanted = {"algorithm": run.algorithm, "drivers": run.drivers, "seed": run.seed, **dict(run.point)}
    try:
        table = read_bytes(data, columns=list(wanted))
    except (ValueError, KeyError) as exc:
        return f"{path.name} lacks its identity columns ({type(exc).__name__})"
    for column, value in wanted.items():
        if column not in table.columns:
            return f"{path.name} lacks its identity columns (no {column})"
        found = [item.item() if hasattr(item, "item") else item for item in table[column].unique()]
        if found != [value]:
            return f"{path.name} holds rows of {column} = {found[0] if found else None!r}, not {value!r}"
    return None


def _difference(others: set, current: Fingerprint) -> str:
    inputs, package, sumo = sorted(others)[0]
    if package != current.package_version:
        return f"quicr-traffic {package}, now {current.package_version}"
    if sumo != current.sumo_version:
        return f"{sumo}, now {current.sumo_version}"
    if len(inputs) == len(current.inputs):
        for item, before, now in zip(current.inputs, _contents(inputs), current.contents):
            if before != now:
                return f"{item.rsplit('=', 1)[0]} changed"
    return "another set of input files"


def read_results(out: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Read ``episodes.parquet`` (or an earlier version's ``episodes.csv``) and ``summary.csv`` of a results directory.

    Raises:
        ScenarioError: the directory holds no assembled results.
    """
    out = Path(out)
    episodes_path = out / EPISODES
    if not _present(episodes_path) and _present(out / EPISODES_CSV):
        episodes_path = out / EPISODES_CSV  # a folder of an earlier version
    if not _present(episodes_path):
        raise ScenarioError(f"{out}: no {EPISODES} here; is it a quicr-traffic results directory?")
    episodes = _read_table(episodes_path, out)
    if episodes is None:
        raise ScenarioError(f"{out}: {episodes_path.name} holds no runs: none finished (see {FAILURES} if it exists)")
    missing = [column for column in EPISODE_COLUMNS if column not in episodes.columns]
    if missing:
        raise ScenarioError(f"{out}: {episodes_path.name} lacks the columns {', '.join(missing)}; "
                            "it is not this tool's table")
    for column in ("drivers", "seed", "episode"):
        if not pd.api.types.is_integer_dtype(episodes[column]) or (episodes[column] < 0).any():
            raise ScenarioError(f"{out}: {episodes_path.name}'s {column} column holds values that are not whole "
                                "numbers >= 0; the table was edited")
    longest = _episodes_of(out)
    if longest is not None and int(episodes["episode"].max()) > longest:
        raise ScenarioError(f"{out}: {episodes_path.name} holds episode {int(episodes['episode'].max())}, past the "
                            f"{longest} episodes of its {CONFIG}; the table was edited")
    summary_path = out / SUMMARY
    summary = None
    if summary_path.exists() or summary_path.is_symlink():
        summary = _read_table(summary_path, out)
    return episodes, summary if summary is not None else summarize(episodes)


def export_csv(out: Path) -> Path:
    """Write ``episodes.csv`` beside a folder's ``episodes.parquet``: the same table as CSV, the bytes
    earlier versions wrote (``quicr-traffic export DIR``, ``run --csv``); returns its path.

    Raises:
        ScenarioError: not a folder this tool wrote, or its table cannot be read.
        OutputError: the file cannot be written.
    """
    out = Path(out)
    if not is_regular(out / MARKER, follow=False):
        raise ScenarioError(f"{out}: not a quicr-traffic results directory (no {MARKER} marker); export writes "
                            "only into folders this tool wrote")
    if not _present(out / EPISODES):
        raise ScenarioError(f"{out}: no {EPISODES} here; is it a quicr-traffic results directory?")
    episodes, _ = read_results(out)
    path = out / EPISODES_CSV
    atomic_write_text(path, csv_text(episodes))
    return path


def _episodes_of(out: Path) -> int | None:
    """``[learning].episodes`` of the folder's ``config.toml`` (None if it cannot be read): an
    evaluation row's ``episode`` counts training episodes done, so it reaches this number."""
    try:
        text = read_regular(out / CONFIG, limit=TEXT_LIMIT).decode("utf-8")
        episodes = tomllib.loads(text)["learning"]["episodes"]
    except (OSError, UnicodeDecodeError, KeyError, TypeError, tomllib.TOMLDecodeError, RecursionError):
        return None
    return episodes if isinstance(episodes, int) else None


def _present(path: Path) -> bool:
    return path.exists() or path.is_symlink()


def _read_table(path: Path, out: Path) -> pd.DataFrame | None:
    """A table of a results folder, Parquet or CSV by its name (None if empty); only a regular file
    inside it is read.

    Raises:
        ScenarioError: a link, a FIFO, a device, or not a table.
    """
    try:
        with open_regular(path) as handle:
            if path.suffix == RUN_TABLE:
                table = read_bytes(handle.read(), threads=True)  # an assembled table: large
                return None if table.empty and not len(table.columns) else table
            return pd.read_csv(handle)
    except pd.errors.EmptyDataError:
        return None
    except UnsafeFileError as exc:
        raise ScenarioError(f"{exc}; is {out} a quicr-traffic results directory?") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: is not a readable table ({type(exc).__name__})") from None


def _make_folder(out: Path) -> list[Path]:
    """Create ``out`` and any missing parents; returns those created, outermost first.

    Raises:
        OutputError: a folder cannot be created (what was created is removed again).
    """
    missing = []
    folder = Path(out)
    while folder != folder.parent:
        try:
            os.lstat(folder)
            break
        except FileNotFoundError:
            missing.append(folder)
            folder = folder.parent
        except OSError as exc:
            raise OutputError(f"{out}: cannot create the results folder ({exc.strerror or exc})") from None
    missing.reverse()
    created: list[Path] = []
    for folder in missing:
        try:
            folder.mkdir()
        except OSError as exc:
            _remove_created(created, out)
            raise OutputError(f"{out}: cannot create the results folder ({exc.strerror or exc})") from None
        created.append(folder)
    return created


def _remove_created(created: list[Path], out: Path) -> None:
    """Undo :func:`_make_folder` after a refusal: a refused study leaves no folder behind.

    Only this tool's own files are removed from a folder it created, and only empty folders.
    """
    if not created:
        return
    out = Path(out)
    if out in created:  # the results folder is this tool's own: its files go too
        for name in (LOCK, MARKER, CONFIG, FAILURES):
            try:
                (out / name).unlink(missing_ok=True)
            except OSError:
                pass
        for name in SUBFOLDERS:
            try:
                (out / name).rmdir()
            except OSError:
                pass
    for folder in reversed(created):
        try:
            folder.rmdir()
        except OSError:
            return
