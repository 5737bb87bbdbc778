"""A campaign of malformed inputs against the ``quicr-traffic`` command, as a black box (issue 23).

Every case writes its files into a fresh folder, runs the command in a subprocess (memory
capped, so a runaway read fails instead of exhausting the machine, and a time limit, so a
hang is a finding), and checks the outcome without looking at how the checks work:

* a *refusal*: exit status 2, one ``quicr-traffic: error:`` line on stderr, nothing on
  stdout, no traceback, and not a byte written or removed anywhere (the case's folder and
  the "outside" folder beside it compared before and after; the results folder's own
  lock file may be re-locked);
* a *survival* (hostile but valid folder contents): exit status 0 and nothing outside
  ``--out`` written or removed; files of the user's that a link points to are untouched.

Run it alone with ``python tests/test_campaign.py`` (prints one line per case; ``--plain``
starts ``python -m quicr_traffic.cli`` afresh for every case, about 1 s of imports each), or
as ``pytest -m faults tests/test_campaign.py``, where every case is a process forked from one
that imported the command once, calling the same entry point (``quicr_traffic.cli.main``).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.faults
TINY = ["--seeds", "1", "--episodes", "3", "--drivers", "6", "--algorithms", "q", "--workers", "1", "--no-plots"]
HIGHWAY = (REPO / "scenarios" / "sumo_highway.toml").read_text()


@dataclass(frozen=True)
class Case:
    """One malformed input: files to make in ``root`` (the cwd), the command's arguments, the expected kind."""

    name: str
    setup: Callable[[Path, Path], None]  # (root, outside) -> None
    args: tuple[str, ...]
    refusal: bool = True


def toml(text: str, name: str = "s.toml") -> Callable[[Path, Path], None]:
    def setup(root: Path, outside: Path) -> None:
        (root / name).write_text(text)
    return setup


def raw(data: bytes, name: str = "s.toml") -> Callable[[Path, Path], None]:
    def setup(root: Path, outside: Path) -> None:
        (root / name).write_bytes(data)
    return setup


def highway(**keys) -> str:
    out = []
    for line in HIGHWAY.splitlines():
        key = line.split("=")[0].strip()
        out.append(f"{key} = {keys[key]}" if key in keys and "=" in line else line)
    return "\n".join(out) + "\n"


ROADS = "[roads]\ncapacity = [10, 20]\nweight = [1, 2]\n"


def run(*extra: str, scenario: str = "s.toml") -> tuple[str, ...]:
    return ("run", scenario, "--out", "out", *TINY, *extra)


# --------------------------------------------------------------------------- folders made from a real results folder

_REFERENCE: dict[str, Path] = {}


def reference_folder() -> Path:
    """A tiny finished results folder, computed once per process (copied into the folder cases)."""
    if "out" not in _REFERENCE:
        base = Path(tempfile.mkdtemp(prefix="quicr-campaign-ref-"))
        (base / "s.toml").write_text('name = "ref"\n' + ROADS)
        proc = command(("run", "s.toml", "--out", "out", *TINY), base)
        assert proc.returncode == 0, proc.stderr
        _REFERENCE["out"] = base / "out"
        _REFERENCE["scenario"] = base / "s.toml"
    return _REFERENCE["out"]


def with_folder(change: Callable[[Path, Path], None]) -> Callable[[Path, Path], None]:
    """A copy of the reference folder as ``out`` (and its scenario as ``s.toml``), then ``change(out, outside)``."""
    def setup(root: Path, outside: Path) -> None:
        shutil.copytree(reference_folder(), root / "out", symlinks=True)
        shutil.copy(_REFERENCE["scenario"], root / "s.toml")
        change(root / "out", outside)
    return setup


def replace_with(relative: str, how: str) -> Callable[[Path, Path], None]:
    """Replace ``out/relative`` with a FIFO, a link to /dev/zero, a link to a user's file outside, or a folder."""
    def change(out: Path, outside: Path) -> None:
        path = out / relative
        data = path.read_bytes() if path.is_file() else b"user's file\n"
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)
        if how == "fifo":
            os.mkfifo(path)
        elif how == "zero":
            path.symlink_to("/dev/zero")
        elif how == "outside":
            target = outside / ("user-" + path.name)
            target.write_bytes(data)
            path.symlink_to(target)
        elif how == "outside-dir":
            target = outside / ("user-" + path.name)
            target.mkdir()
            (target / "q-n6-s0.parquet").write_text("mine\n")
            path.symlink_to(target)
        elif how == "file":
            path.write_text("not a folder\n")
        else:
            raise ValueError(how)
    return change


def foreign(config: str) -> Callable[[Path, Path], None]:
    def setup(root: Path, outside: Path) -> None:
        (root / "out" / "runs").mkdir(parents=True)
        (root / "out" / "config.toml").write_text(config)
        (root / "out" / "runs" / "q-n6-s0.parquet").write_text("mine\n")
        (root / "s.toml").write_text(ROADS)
    return setup


# --------------------------------------------------------------------------- the cases

CASES: list[Case] = [
    # The scenario file itself.
    Case("scenario is a folder", lambda r, o: (r / "s.toml").mkdir(), run()),
    Case("scenario links to /dev/zero", lambda r, o: (r / "s.toml").symlink_to("/dev/zero"), run()),
    Case("scenario is a FIFO", lambda r, o: os.mkfifo(r / "s.toml"), run()),
    Case("scenario of 17 MB", raw(b'name = "big"\n' + b"#" * (17 * 2**20) + b"\n"), run()),
    Case("scenario not UTF-8", raw(b'name = "\xff\xfe"\n'), run()),
    Case("scenario with a NUL byte", raw(b'name = "a"\n\x00\n'), run()),
    Case("scenario with a byte-order mark", raw("\ufeffname = 'bom'\n".encode()), run()),
    Case("inline tables nested 50,000 deep", toml("x = " + "{a = " * 50_000 + "1" + "}" * 50_000), run()),
    Case("arrays nested 3,000 deep in capacity", toml("[roads]\ncapacity = " + "[" * 3000 + "]" * 3000), run()),
    Case("unknown top-level key", toml('name = "x"\ncolour = "red"\n'), run()),
    Case("[[roads]] as an array of tables", toml("[[roads]]\ncapacity = [1]\n"), run()),
    Case("capacity a string", toml('[roads]\ncapacity = "abc"\nweight = [1]\n'), run()),
    Case("capacity empty", toml("[roads]\ncapacity = []\nweight = []\n"), run()),
    Case("capacity nan", toml("[roads]\ncapacity = [nan]\nweight = [1]\n"), run()),
    Case("capacity inf", toml("[roads]\ncapacity = [inf]\nweight = [1]\n"), run()),
    Case("weight -inf", toml("[roads]\ncapacity = [1, 2]\nweight = [-inf, 1]\n"), run()),
    Case("weights of another length", toml("[roads]\ncapacity = [1, 2]\nweight = [1]\n"), run()),
    Case("reference_drivers 0", toml(ROADS + "reference_drivers = 0\n"), run()),
    Case("a weight as a boolean", toml("[roads]\ncapacity = [1, 2]\nweight = [true, 1]\n"), run()),
    Case("driver count 0", toml(ROADS + "[drivers]\ncount = 0\n"), ("run", "s.toml", "--out", "out")),
    Case("driver count a float", toml(ROADS + "[drivers]\ncount = 1e3\n"), ("run", "s.toml", "--out", "out")),
    Case("driver count beyond 64 bits", toml(ROADS + "[drivers]\ncount = 9223372036854775807\n"),
         ("run", "s.toml", "--out", "out")),
    Case("episodes 10^18", toml(ROADS + "[learning]\nepisodes = 1000000000000000000\n"), ("run", "s.toml", "--out", "out")),
    Case("horizon 10^9", toml(ROADS + "[episode]\nhorizon = 1000000000\n"), ("run", "s.toml", "--out", "out")),
    Case("seeds a boolean", toml(ROADS + "[learning]\nseeds = true\n"), ("run", "s.toml", "--out", "out")),
    Case("epsilon 2", toml(ROADS + "[learning]\nepsilon = 2\n"), run()),
    Case("epsilon an empty list", toml(ROADS + "[learning]\nepsilon = []\n"), run()),
    Case("alpha 0", toml(ROADS + "[learning]\nalpha = 0\n"), run()),
    Case("lambda 2", toml(ROADS + '[learning]\nrule = "q_lambda"\nlambda = 2\n'), run()),
    Case("lambda with rule q", toml(ROADS + "[learning]\nlambda = 0.5\n"), run()),
    Case("kind unknown", toml(ROADS + '[episode]\nkind = "weird"\n'), run()),
    Case("single-step with horizon 3", toml(ROADS + '[episode]\nkind = "single-step"\nhorizon = 3\n'), run()),
    Case("algorithms repeated", toml(ROADS + '[learning]\nalgorithms = ["q", "q"]\n'), ("run", "s.toml", "--out", "out")),
    Case("engine unknown", toml(ROADS + '[learning]\nengine = "cuda"\n'), run()),
    Case("model unknown", toml('model = "grid"\n'), run()),
    Case("gridworld with [roads]", toml('model = "gridworld"\n' + ROADS), run()),
    Case("grid side 1", toml('model = "gridworld"\n[grid]\nside = 1\n'), run()),
    Case("grid attractor_sigma nan", toml('model = "gridworld"\n[grid]\nattractor_sigma = nan\n'), run()),
    Case("name with a tab", toml('name = "a\\tb"\n' + ROADS), ("run", "s.toml", *TINY)),
    Case("name of 101 characters, no --out", toml(f'name = "{"n" * 101}"\n' + ROADS), ("run", "s.toml", *TINY)),
    Case("[sumo] on the abstract model", toml(ROADS + '[sumo]\nedge = "highway"\n'), run()),
    Case("sumo network empty string", toml(highway(network='""')), run()),
    Case("sumo network /etc/passwd", toml(highway(network='"/etc/passwd"')), run()),
    Case("sumo network a FIFO", lambda r, o: (os.mkfifo(r / "n.net.xml"), toml(highway(network='"n.net.xml"'))(r, o)),
         run()),
    Case("sumo route empty", toml(highway(route="[]")), run()),
    Case("sumo background vehicles -1", toml(highway(background_vehicles="-1")), run()),
    Case("sumo decision_interval nan", toml(highway(decision_interval="nan")), run()),
    Case("sumo interval not a multiple of the step", toml(highway(decision_interval="10.5", step_length="1.0")), run()),
    Case("calibrated utility without a table", toml(ROADS + 'utility = "calibrated"\n'), run()),
    Case("calibration table /etc/passwd", toml(ROADS + 'utility = "calibrated"\ncalibration = "/etc/passwd"\n'), run()),
    Case("calibration table a folder", toml(ROADS + 'utility = "calibrated"\ncalibration = "."\n'), run()),
    # Flags.
    Case("--seeds abc", toml(ROADS), run("--seeds", "abc")),
    Case("--drivers 0", toml(ROADS), run("--drivers", "0")),
    Case("an unknown flag", toml(ROADS), run("--colour", "red")),
    Case("two scenarios", toml(ROADS), ("run", "s.toml", "s.toml", "--out", "out")),
    Case("--scheduler not an address", toml(ROADS), run("--scheduler", "foo")),
    Case("--snapshots on the abstract model", toml(ROADS), run("--snapshots", "1")),
    Case("--save-q on the grid world", toml('model = "gridworld"\n'), run("--save-q")),
    Case("--epsilon repeated", toml(ROADS), run("--epsilon", "0.1,0.1")),
    Case("--out an existing file", lambda r, o: ((r / "out").write_text("mine\n"), toml(ROADS)(r, o)), run()),
    Case("--out under a file, with a line break in its name",
         lambda r, o: ((r / "a\nb").write_text("mine\n"), toml(ROADS)(r, o)),
         ("run", "s.toml", "--out", "a\nb/c", *TINY)),
    Case("--out empty (the current folder)", toml(ROADS), ("run", "s.toml", "--out", "", *TINY)),
    Case("--out a link to /dev/null", lambda r, o: ((r / "out").symlink_to("/dev/null"), toml(ROADS)(r, o)), run()),
    Case("a scenario that does not exist", lambda r, o: None, run(scenario="nope.toml")),
    Case("a built-in that does not exist", lambda r, o: None, ("run", "nope", "--out", "out")),
    # plot, analyze, calibrate.
    Case("plot a folder that does not exist", lambda r, o: None, ("plot", "nowhere")),
    Case("plot: episodes.parquet a FIFO", with_folder(replace_with("episodes.parquet", "fifo")), ("plot", "out")),
    Case("plot: episodes.parquet binary garbage",
         with_folder(lambda out, o: (out / "episodes.parquet").write_bytes(bytes(range(256)) * 64)), ("plot", "out")),
    Case("plot: episodes.parquet links to /dev/zero", with_folder(replace_with("episodes.parquet", "zero")), ("plot", "out")),
    Case("analyze a folder without tables", lambda r, o: (r / "empty").mkdir(), ("analyze", "empty")),
    Case("calibrate an abstract scenario", toml(ROADS), ("calibrate", "s.toml", "--out", "cal")),
    Case("calibrate --uniform without --neighbours", lambda r, o: None,
         ("calibrate", "sumo_ring", "--uniform", "5", "--out", "cal")),
    # Results folders.
    Case("config.toml a FIFO", with_folder(replace_with("config.toml", "fifo")), run()),
    Case("config.toml links to /dev/zero", with_folder(replace_with("config.toml", "zero")), run()),
    Case("config.toml links to a user's file", with_folder(replace_with("config.toml", "outside")), run()),
    Case("runs/ links to a folder outside", with_folder(replace_with("runs", "outside-dir")), run()),
    Case("runs/ links outside, with --force", with_folder(replace_with("runs", "outside-dir")), run("--force")),
    Case("runs/ is a file", with_folder(replace_with("runs", "file")), run()),
    Case("snapshots/ links to a folder outside", with_folder(replace_with("snapshots", "outside-dir")), run("--force")),
    Case("the lock links to a user's file", with_folder(replace_with(".quicr-traffic.lock", "outside")), run()),
    Case("the lock is a FIFO", with_folder(replace_with(".quicr-traffic.lock", "fifo")), run()),
    Case("the marker links to a user's file, in a foreign folder",
         lambda r, o: (foreign("")(r, o), (o / "m").write_text("x"), (r / "out" / ".quicr-traffic").symlink_to(o / "m")),
         run("--force")),
    Case("a foreign folder with runs/ and an empty config.toml", foreign(""), run("--force")),
    Case("a foreign folder whose config.toml names a scenario", foreign('name = "x"\n'), run("--force")),
    # Hostile but valid: the study survives, and nothing outside --out is touched.
    Case("a run CSV links to a user's file", with_folder(replace_with("runs/q-n6-s0.parquet", "outside")), run(),
         refusal=False),
    Case("a run record links to a user's file", with_folder(replace_with("runs/q-n6-s0.toml", "outside")), run(),
         refusal=False),
    Case("a run CSV is a FIFO", with_folder(replace_with("runs/q-n6-s0.parquet", "fifo")), run(), refusal=False),
    Case("episodes.parquet links to a user's file", with_folder(replace_with("episodes.parquet", "outside")), run(),
         refusal=False),
    Case("plot: a figure links to a user's file", with_folder(replace_with("learning_curves.png", "outside")),
         ("plot", "out"), refusal=False),
]


# --------------------------------------------------------------------------- running and judging


def command(args: tuple[str, ...], cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("PYTHONWARNINGS", None)

    def cap_memory():  # a runaway read fails with MemoryError instead of taking the machine
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (6 * 2**30, 6 * 2**30))

    return subprocess.run([sys.executable, "-m", "quicr_traffic.cli", *args], cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=timeout, preexec_fn=cap_memory)


def tree(root: Path) -> dict[str, str]:
    """Every entry under ``root`` (links not followed): a file's sha256, a link's target, a folder, a FIFO."""
    found = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            rel = str(path.relative_to(root))
            if path.is_symlink():
                found[rel] = "link -> " + os.readlink(path)
            elif path.is_dir():
                found[rel] = "folder"
            elif path.is_fifo():
                found[rel] = "fifo"
            else:
                found[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
    return found


def prepare(case: Case, workdir: Path) -> tuple[dict, dict]:
    """Make a case's files; returns the trees of its folder and of the outside folder."""
    root, outside = workdir / "root", workdir / "outside"
    root.mkdir()
    outside.mkdir()
    (outside / "sentinel.txt").write_text("the user's\n")
    case.setup(root, outside)
    return tree(root), tree(outside)


def judge(case: Case, workdir: Path, before: tuple[dict, dict], result: dict) -> str | None:
    """Whether a case held (None), else what went wrong; ``result``: its exit status and output."""
    root, outside = workdir / "root", workdir / "outside"
    before_root, before_outside = before
    if result["hung"]:
        return "hung for 60 s"
    after_root, after_outside = tree(root), tree(outside)
    stderr, stdout, code = result["stderr"], result["stdout"], result["code"]
    if after_outside != before_outside:
        return f"wrote outside --out: {sorted(set(after_outside.items()) ^ set(before_outside.items()))[:3]}"
    if "Traceback" in stderr:
        return f"traceback: {stderr.strip().splitlines()[-1][:200]}"
    if not case.refusal:
        return None if code == 0 else f"exit {code}: {stderr.strip()[-300:]}"
    lines = stderr.strip().splitlines()
    if code != 2:
        return f"exit {code} (expected 2): {stderr.strip()[-300:]}"
    if len(lines) != 1 or not lines[0].startswith("quicr-traffic: error: ") or stdout:
        return f"not one error line: {stderr[:300]!r} stdout {stdout[:100]!r}"
    if len(lines[0]) > 4000:
        return f"a line of {len(lines[0])} characters"
    lock = "out/.quicr-traffic.lock"
    changed = {k for k in set(before_root) | set(after_root) if before_root.get(k) != after_root.get(k)}
    if lock in before_root and before_root[lock] != "fifo" and not before_root[lock].startswith("link"):
        changed.discard(lock)  # the tool's own lock of a folder it owns: re-locked, its pid rewritten
    if changed:
        return f"wrote or removed {sorted(changed)[:3]}"
    return None


def run_plain(jobs: list[tuple[tuple[str, ...], Path]]) -> list[dict]:
    """Each job as its own ``python -m quicr_traffic.cli`` process (two at a time)."""
    def one(job):
        try:
            proc = command(job[0], job[1])
        except subprocess.TimeoutExpired:
            return {"hung": True}
        return {"hung": False, "code": proc.returncode, "stdout": proc.stdout, "stderr": proc.stderr}

    with ThreadPoolExecutor(2) as pool:
        return list(pool.map(one, jobs))


def run_forked(jobs: list[tuple[tuple[str, ...], Path]]) -> list[dict]:
    """Each job as a process forked from one that imported the command once (``serve``): the same
    entry point, its own exit status, stdin, stdout and stderr, in a fraction of the time."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("PYTHONWARNINGS", None)
    payload = json.dumps([[list(args), str(cwd)] for args, cwd in jobs])
    proc = subprocess.run([sys.executable, __file__, "--serve"], input=payload, capture_output=True, text=True,
                          env=env, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


def serve() -> None:
    """Read ``[[args, cwd], ...]`` on stdin; run ``quicr_traffic.cli.main(args)`` in a forked child per job."""
    import resource
    import signal
    import time
    import traceback

    import pandas  # noqa: F401  (imported once, before the forks: what makes them quick)

    from quicr_traffic import cli, experiment, results, scenario, study  # noqa: F401

    jobs = json.load(sys.stdin)
    outcomes = []
    for args, cwd in jobs:
        with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
            pid = os.fork()
            if pid == 0:  # the child: the command, as its own process
                code = 1
                try:
                    os.chdir(cwd)
                    resource.setrlimit(resource.RLIMIT_AS, (6 * 2**30, 6 * 2**30))
                    sys.stdin = open(os.devnull)
                    os.dup2(out.fileno(), 1)
                    os.dup2(err.fileno(), 2)
                    code = cli.main(args)
                except SystemExit as exc:
                    code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
                    if isinstance(exc.code, str):
                        print(exc.code, file=sys.stderr)
                except BaseException:
                    traceback.print_exc()
                    code = 1
                finally:
                    sys.stdout.flush()
                    sys.stderr.flush()
                    os._exit(code)
            deadline = time.monotonic() + 60
            hung = False
            while True:
                done, status = os.waitpid(pid, os.WNOHANG)
                if done:
                    break
                if time.monotonic() > deadline:
                    os.kill(pid, signal.SIGKILL)
                    os.waitpid(pid, 0)
                    hung = True
                    break
                time.sleep(0.01)
            out.seek(0)
            err.seek(0)
            outcomes.append({"hung": hung, "code": None if hung else os.waitstatus_to_exitcode(status),
                             "stdout": out.read().decode(errors="replace"), "stderr": err.read().decode(errors="replace")})
    json.dump(outcomes, sys.stdout)


def campaign(runner=run_forked) -> list[tuple[Case, str | None]]:
    reference_folder()
    base = Path(tempfile.mkdtemp(prefix="quicr-campaign-"))
    try:
        workdirs = [base / f"case{index:03d}" for index in range(len(CASES))]
        befores = []
        for case, workdir in zip(CASES, workdirs):
            workdir.mkdir()
            befores.append(prepare(case, workdir))
        outcomes = runner([(case.args, workdir / "root") for case, workdir in zip(CASES, workdirs)])
        return [(case, judge(case, workdir, before, outcome))
                for case, workdir, before, outcome in zip(CASES, workdirs, befores, outcomes)]
    finally:
        shutil.rmtree(base, ignore_errors=True)
        shutil.rmtree(_REFERENCE["out"].parent, ignore_errors=True)
        _REFERENCE.clear()


def test_the_campaign_of_malformed_inputs_finds_nothing():
    assert len(CASES) >= 40 and len({c.name for c in CASES}) == len(CASES)
    findings = [f"{case.name}: {problem}" for case, problem in campaign() if problem is not None]
    assert findings == []


if __name__ == "__main__":
    if "--serve" in sys.argv:
        serve()
        sys.exit(0)
    outcomes = campaign(run_plain if "--plain" in sys.argv else run_forked)
    for case, problem in outcomes:
        print(f"{'FOUND' if problem else 'held '}  {'refusal ' if case.refusal else 'survival'}  {case.name}"
              + (f": {problem}" if problem else ""))
    found = sum(problem is not None for _, problem in outcomes)
    refusals = sum(case.refusal for case, _ in outcomes)
    print(f"{len(outcomes)} cases ({refusals} refusals, {len(outcomes) - refusals} survivals): "
          f"{len(outcomes) - found} held, {found} found")
    sys.exit(1 if found else 0)
