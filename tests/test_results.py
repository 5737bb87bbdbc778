"""The results folder under faults: damaged run files, changed inputs, a second writer, --force, leftovers.

Each test reproduces one fault of issue 11 on a tiny scenario and checks what happens to the
finished runs and to the tables; the README's "What survives what" lists them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import os
import shutil
import tomllib
from pathlib import Path

import pandas as pd
import pytest

import faulty_tasks
from quicr_traffic import results
from quicr_traffic import scenario as sio
from quicr_traffic.errors import OutputError, ScenarioError
from quicr_traffic.results import ResultStore, fingerprint
from quicr_traffic.study import run_study

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.faults


def tiny(name: str = "tiny", **overrides) -> sio.Scenario:
    """traffic_50 with a tiny budget: q and dl, 20 drivers, 3 seeds, 20 episodes."""
    base = dataclasses.replace(sio.builtin("traffic_50"), name=name)
    values = {"seeds": 3, "episodes": 20, "drivers": (20,), "algorithms": ("q", "dl")} | overrides
    return sio.with_overrides(base, **values)


def study(out: Path, s: sio.Scenario | None = None, **kwargs):
    kwargs = {"workers": 1, "progress": False, "plots": False} | kwargs
    return run_study(s or tiny(), out, **kwargs)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny scenario, computed once: the expected tables, and a folder to copy."""
    out = tmp_path_factory.mktemp("reference") / "out"
    return study(out)


@pytest.fixture
def folder(reference, tmp_path) -> Path:
    """A private copy of the reference results folder."""
    dest = tmp_path / "out"
    shutil.copytree(reference.out, dest)
    return dest


def rerun(out: Path, **kwargs):
    """Rerun the study; returns it and its notices about damaged runs (the count of finished
    runs is announced too, and checked where it matters)."""
    notices: list[str] = []
    result = study(out, notice=notices.append, **kwargs)
    return result, [line for line in notices if "already finished" not in line]


# --------------------------------------------------------------------------- 1. damaged run files


def test_a_run_record_holds_the_row_count_and_sha256_of_its_file(reference):
    info = tomllib.loads((reference.out / "runs" / "q-n20-s1.toml").read_text())
    data = (reference.out / "runs" / "q-n20-s1.parquet").read_bytes()
    assert info["rows"] == 20 == len(pd.read_parquet(reference.out / "runs" / "q-n20-s1.parquet"))
    assert info["sha256"] == hashlib.sha256(data).hexdigest() and info["format"] == "parquet"


@pytest.mark.parametrize("damage", ["halved", "empty", "not a table", "one byte changed", "another run's table"])
def test_a_damaged_run_file_is_recomputed_and_said_so(damage, folder, reference):
    # q-n20-s1 sits in the middle of the sort order, where a truncation used to break the
    # assembly halfway (after the episode table had been overwritten).
    path = folder / "runs" / "q-n20-s1.parquet"
    data = path.read_bytes()
    if damage == "halved":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "not a table":
        path.write_bytes(b"a,b\n1,2\n")
    elif damage == "one byte changed":
        middle = len(data) // 2
        path.write_bytes(data[:middle] + bytes([data[middle] ^ 1]) + data[middle + 1:])
    else:  # a valid Parquet table, of another run
        shutil.copy(folder / "runs" / "q-n20-s0.parquet", path)
    result, notices = rerun(folder)
    assert (result.computed, result.skipped, result.damaged) == (1, 5, 1)
    assert len(notices) == 1 and notices[0].startswith("q-n20-s1: q-n20-s1.parquet") and "recomputing it" in notices[0]
    pd.testing.assert_frame_equal(result.episodes, reference.episodes)
    pd.testing.assert_frame_equal(pd.read_csv(folder / "summary.csv"), reference.summary)
    assert (folder / "episodes.parquet").read_bytes() == (reference.out / "episodes.parquet").read_bytes()
    assert not result.episodes.isna().any().any() and result.summary["final_performance_mean"].notna().all()


@pytest.mark.parametrize("garbage", ['drivers = "abc"', "rows = 7", "sha256 = 12", "= broken toml ="])
def test_a_garbage_value_in_a_run_toml_is_recomputed_not_a_traceback(garbage, folder, reference):
    path = folder / "runs" / "dl-n20-s0.toml"
    key = garbage.split(" = ")[0]
    lines = [line for line in path.read_text().splitlines() if not line.startswith(f"{key} =")]
    path.write_text("\n".join([garbage, *lines]) + "\n")
    result, notices = rerun(folder)
    assert (result.computed, result.damaged) == (1, 1)
    assert len(notices) == 1 and notices[0].startswith("dl-n20-s0: ")
    pd.testing.assert_frame_equal(result.episodes, reference.episodes)


def test_tables_are_replaced_only_once_both_are_built(folder, monkeypatch):
    # A failure while building the tables (here: the summary) leaves the previous ones intact.
    before = {name: (folder / name).read_bytes() for name in ("episodes.parquet", "summary.csv")}
    for suffix in (".parquet", ".toml"):
        (folder / "runs" / f"q-n20-s2{suffix}").unlink()  # the tables would change

    def broken(episodes, **kwargs):
        raise RuntimeError("injected: summary fails")

    monkeypatch.setattr(results, "summarize", broken)
    with pytest.raises(RuntimeError, match="injected"):
        study(folder, task_fn=faulty_tasks.always_fail, retry_delay=0.0)
    assert {name: (folder / name).read_bytes() for name in before} == before


def test_run_files_are_fsynced_before_they_are_renamed(tmp_path, monkeypatch):
    synced: set[int] = set()
    renamed: list[tuple[str, bool]] = []
    fsync, replace = os.fsync, os.replace

    def spy_fsync(fd):
        synced.add(os.fstat(fd).st_ino)
        fsync(fd)

    def spy_replace(src, dst):
        renamed.append((Path(dst).name, os.stat(src).st_ino in synced))
        replace(src, dst)

    monkeypatch.setattr(results.os, "fsync", spy_fsync)
    monkeypatch.setattr(results.os, "replace", spy_replace)
    study(tmp_path / "out", tiny(seeds=1, algorithms=("q",)))
    names = dict(renamed)
    assert {"q-n20-s0.parquet", "q-n20-s0.toml", "episodes.parquet", "summary.csv", "config.toml"} <= set(names)
    assert all(names.values()), [name for name, ok in renamed if not ok]


# --------------------------------------------------------------------------- 2. what a run depends on


def test_the_inputs_of_a_scenario_come_from_one_place(tmp_path):
    abstract = tiny()
    assert abstract.input_paths() == ()
    fp = fingerprint(abstract)
    assert fp.inputs == () and fp.sumo_version == "not used" and fp.package_version == results.__version__
    sumo = sio.builtin("sumo_highway")
    assert sumo.input_paths() == (sumo.sumo.network_path().resolve(),)
    fp = fingerprint(sumo)
    sha = hashlib.sha256(sumo.sumo.network_path().read_bytes()).hexdigest()
    assert fp.inputs == (f"{sumo.sumo.network_path().resolve()}={sha}",)
    assert fp.sumo_version.startswith("libsumo 1.")


def test_another_package_version_is_refused_like_another_scenario(folder, monkeypatch):
    monkeypatch.setattr(results, "__version__", "9.9.9")
    with pytest.raises(ScenarioError, match=r"other inputs \(quicr-traffic 0\.1\.0, now 9\.9\.9\)"):
        study(folder)
    assert len(list((folder / "runs").glob("*.toml"))) == 6
    result = study(folder, force=True)
    assert (result.computed, result.skipped) == (6, 0)


def sumo_scenario(network: Path, name: str = "net-edit") -> sio.Scenario:
    text = f"""
name = "{name}"
model = "sumo"
[roads]
capacity = [10, 5, 3]
weight = [1, 5, 10]
[drivers]
count = 6
[episode]
horizon = 2
[learning]
algorithms = ["quicr"]
episodes = 2
seeds = 2
[sumo]
network = "{network}"
edge = "highway"
"""
    return sio.loads(text)


def test_an_edited_network_between_runs_is_refused_not_mixed(tmp_path):
    network = tmp_path / "highway3.net.xml"
    shutil.copy(REPO / "networks" / "highway3.net.xml", network)
    s = sumo_scenario(network)
    out = tmp_path / "out"
    first = study(out, sio.with_overrides(s, seeds=1))  # an "interrupted" sweep: 1 of its 2 runs
    assert first.computed == 1
    network.write_text(network.read_text().replace('speed="30.00"', 'speed="20.00"'))
    with pytest.raises(ScenarioError, match=f"other inputs \\({network} changed\\)"):
        study(out, sio.with_overrides(s, seeds=1))
    assert len(list((out / "runs").glob("*.toml"))) == 1  # the old run is kept, untouched
    again = study(out, sio.with_overrides(s, seeds=1), force=True)
    assert (again.computed, again.skipped) == (1, 0)


def test_a_moved_checkout_keeps_its_runs_and_an_edit_after_the_move_is_still_refused(tmp_path, monkeypatch):
    """Records name their inputs by absolute path; the check compares contents, so results
    computed in one checkout (or worktree) are reused from another, and only an edit is refused."""
    s = sio.with_overrides(sio.builtin("sumo_highway"), drivers=(6,), seeds=1, episodes=2, algorithms=("quicr",))
    out = tmp_path / "out"
    assert study(out, s).computed == 1
    record = next((out / "runs").glob("*.toml"))
    network = str(s.sumo.network_path().resolve())
    elsewhere = "/somewhere/else/networks/highway9.net.xml"
    # As if computed where the network had another absolute path, with that path's key:
    # a record from before the key ignored locations.
    old_inputs = (f"{elsewhere}={hashlib.sha256(s.sumo.network_path().read_bytes()).hexdigest()}",)
    old = results.Fingerprint(s.run_digest(), old_inputs, results.__version__, fingerprint(s).sumo_version)
    old_key = hashlib.sha256("\n".join((old.digest, *old.inputs, old.package_version, old.sumo_version))
                             .encode()).hexdigest()[:16]
    text = record.read_text().replace(network, elsewhere)
    text = text.replace(f'fingerprint = "{fingerprint(s).key}"', f'fingerprint = "{old_key}"')
    assert elsewhere in text and old_key in text
    record.write_text(text)
    again = study(out, s)
    assert (again.computed, again.skipped) == (0, 1)
    # The same record against an edited network: refused, naming the file.
    edited = tmp_path / "highway9.net.xml"
    edited.write_text(s.sumo.network_path().read_text().replace('speed="30.00"', 'speed="20.00"', 1))
    assert edited.read_text() != s.sumo.network_path().read_text()
    monkeypatch.setattr(sio.Scenario, "input_paths", lambda self: (edited,))
    with pytest.raises(ScenarioError, match=f"other inputs \\({edited} changed\\)"):
        study(out, s)


# --------------------------------------------------------------------------- 6. one writer, and --force only on our folders


def test_a_second_writer_is_refused_while_the_first_holds_the_folder(folder):
    with ResultStore(folder, tiny()):
        with pytest.raises(OutputError, match=rf"another quicr-traffic run \(pid {os.getpid()}\) is writing here"):
            study(folder)
        with pytest.raises(OutputError, match="another quicr-traffic run"):
            study(folder, tiny(seeds=1), force=True)
    assert sio.load(folder / "config.toml") == tiny()  # the first writer's scenario is still there
    assert len(list((folder / "runs").glob("*.toml"))) == 6
    result = study(folder)  # released
    assert result.skipped == 6


def test_force_is_refused_on_a_folder_this_tool_did_not_write(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "summary.csv").write_text("my,own\n1,2\n")
    (out / "figure.png").write_bytes(b"png")
    (out / "config.toml").write_text('name = "not a scenario of this tool"\n')
    with pytest.raises(OutputError, match="not a quicr-traffic results directory"):
        study(out, force=True)
    assert sorted(p.name for p in out.iterdir()) == ["config.toml", "figure.png", "summary.csv"]
    assert (out / "summary.csv").read_text() == "my,own\n1,2\n"


def test_force_deletes_only_the_files_this_tool_wrote(folder):
    (folder / "notes.txt").write_text("mine")
    (folder / "poster.png").write_bytes(b"mine")
    (folder / "runs" / "mine.txt").write_text("mine")
    result = study(folder, tiny(seeds=1, algorithms=("q",)), force=True)
    assert result.computed == 1
    assert (folder / "notes.txt").read_text() == "mine" and (folder / "poster.png").read_bytes() == b"mine"
    assert sorted(p.name for p in (folder / "runs").iterdir()) == ["mine.txt", "q-n20-s0.parquet", "q-n20-s0.toml"]


# --------------------------------------------------------------------------- 7. leftovers of a killed run


def test_stale_temporary_files_of_a_killed_run_are_removed_on_the_next(folder):
    stale = [folder / ".episodes.parquet.k2j4_x9a.tmp", folder / "runs" / ".q-n20-s0.parquet.abc_123.tmp"]
    for path in stale:
        path.write_text("half a file")
    (folder / "keep.tmp").write_text("not ours")
    result = study(folder)
    assert result.skipped == 6
    assert not any(path.exists() for path in stale)
    assert (folder / "keep.tmp").exists()


# --------------------------------------------------------------------------- 9. the name is one folder


@pytest.mark.parametrize("name", ["../../x", "/tmp/x", "", " ", "..", "a\nb", "a\x00b", "a\\b"])
def test_a_name_that_is_not_one_safe_folder_name_is_refused(name):
    with pytest.raises(ScenarioError, match="^name: expected"):
        tiny(name=name)
    text = "name = " + sio.toml_value(name) + "\n"
    with pytest.raises(ScenarioError, match="<scenario>: name: expected"):
        sio.loads(text)


# --------------------------------------------------------------------------- 10. a folder turned against its owner (issue 23)


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every regular file under ``folder`` (links not followed), by relative path, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.is_symlink()}


@pytest.mark.parametrize("link", ["symbolic", "hard"])
def test_a_lock_file_linked_to_a_users_file_is_refused_and_the_file_untouched(link, folder, tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\n")
    (folder / ".quicr-traffic.lock").unlink()
    if link == "symbolic":
        (folder / ".quicr-traffic.lock").symlink_to(notes)
    else:
        os.link(notes, folder / ".quicr-traffic.lock")
    before = snapshot(folder)
    with pytest.raises(OutputError, match=r"\.quicr-traffic\.lock: .*(symbolic link|hard link)"):
        study(folder)
    assert notes.read_text() == "my notes\n"
    assert snapshot(folder) == before


@pytest.mark.parametrize("config", ["", 'name = "x"\n'])
@pytest.mark.parametrize("force", [False, True])
def test_a_users_folder_with_runs_and_a_config_is_not_taken_for_a_results_folder(config, force, tmp_path):
    out = tmp_path / "mine"
    (out / "runs").mkdir(parents=True)
    (out / "config.toml").write_text(config)
    for name in ("summary.csv", "episodes.csv", "runs/q-n20-s0.csv"):
        (out / name).write_text("my own table\n")
    before = snapshot(out)
    with pytest.raises(OutputError, match="not a quicr-traffic results directory"):
        study(out, force=force)
    assert snapshot(out) == before
    assert not (out / ".quicr-traffic.lock").exists()


def test_a_results_folder_from_before_the_marker_is_still_resumed(folder):
    # What the marker-less heuristic is for: a folder this tool wrote (its config.toml's header).
    (folder / ".quicr-traffic").unlink()
    (folder / ".quicr-traffic.lock").unlink()
    assert (folder / "config.toml").read_text().startswith(results.CONFIG_HEADER)
    assert study(folder).skipped == 6


@pytest.mark.parametrize("force", [False, True])
def test_a_runs_folder_linked_out_of_the_results_folder_is_refused(force, folder, tmp_path):
    user = tmp_path / "userruns"
    shutil.move(folder / "runs", user)
    (folder / "runs").symlink_to(user)
    (user / "mine.txt").write_text("mine")
    before, mine = snapshot(folder), snapshot(user)
    with pytest.raises(OutputError, match=r"runs: is a symbolic link"):
        study(folder, tiny(seeds=1) if force else None, force=force)
    assert snapshot(user) == mine  # no run file there overwritten or deleted
    assert snapshot(folder) == before


def test_a_snapshots_folder_linked_out_is_refused(folder, tmp_path):
    (tmp_path / "elsewhere").mkdir()
    (folder / "snapshots").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(OutputError, match=r"snapshots: is a symbolic link"):
        study(folder, force=True)


def _alarm(seconds: int):
    import signal

    def fail(signum, frame):
        raise AssertionError(f"blocked for {seconds} s")

    signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)


@pytest.mark.parametrize("special", ["fifo", "/dev/zero", "link to a user's file", "folder"])
def test_a_special_file_among_the_run_files_is_recomputed_not_read(special, folder, reference, tmp_path):
    import signal

    path = folder / "runs" / "q-n20-s2.parquet"
    path.unlink()
    user = tmp_path / "user.csv"
    user.write_bytes((reference.out / "runs" / "q-n20-s2.parquet").read_bytes())  # even the right bytes
    if special == "fifo":
        os.mkfifo(path)
    elif special == "/dev/zero":
        path.symlink_to("/dev/zero")
    elif special == "folder":
        path.mkdir()
    else:
        path.symlink_to(user)
    before = user.read_bytes()
    _alarm(60)
    try:
        if special == "folder":  # a folder cannot be replaced by a file: one line, nothing deleted
            with pytest.raises(OutputError, match="q-n20-s2.parquet"):
                rerun(folder)
            return
        result, notices = rerun(folder)
    finally:
        signal.alarm(0)
    assert (result.computed, result.damaged) == (1, 1)
    assert len(notices) == 1 and notices[0].startswith("q-n20-s2: q-n20-s2.parquet") and "regular" in notices[0] \
        or "symbolic link" in notices[0]
    pd.testing.assert_frame_equal(result.episodes, reference.episodes)
    assert user.read_bytes() == before
    assert not path.is_symlink() and path.is_file()


def test_a_special_run_record_is_recomputed_not_read(folder, reference):
    import signal

    meta = folder / "runs" / "dl-n20-s1.toml"
    meta.unlink()
    os.mkfifo(meta)
    _alarm(60)
    try:
        result, notices = rerun(folder)
    finally:
        signal.alarm(0)
    assert (result.computed, result.damaged) == (1, 1)
    assert "FIFO" in notices[0]
    pd.testing.assert_frame_equal(result.episodes, reference.episodes)


def _forge(folder: Path, source: str, target: str, seed: int) -> None:
    """Copy ``source``'s table file as ``target``'s, and its record with the run and seed lines edited."""
    runs = folder / "runs"
    shutil.copy(runs / f"{source}.parquet", runs / f"{target}.parquet")
    lines = (runs / f"{source}.toml").read_text().splitlines()
    edited = [f'run = "{target}"' if line.startswith("run =") else f"seed = {seed}" if line.startswith("seed =")
              else line for line in lines]
    (runs / f"{target}.toml").write_text("\n".join(edited) + "\n")


def test_a_run_record_forged_from_another_run_is_recomputed(folder, reference):
    _forge(folder, "q-n20-s0", "q-n20-s1", 1)
    info = tomllib.loads((folder / "runs" / "q-n20-s1.toml").read_text())
    assert info["sha256"] == hashlib.sha256((folder / "runs" / "q-n20-s1.parquet").read_bytes()).hexdigest()
    result, notices = rerun(folder)
    assert (result.computed, result.damaged) == (1, 1)
    assert notices[0].startswith("q-n20-s1: q-n20-s1.parquet")
    pd.testing.assert_frame_equal(result.episodes, reference.episodes)
    assert sorted(result.episodes.query("algorithm == 'q'")["seed"].unique()) == [0, 1, 2]


def test_a_forged_record_with_a_recomputed_binding_is_still_caught_by_the_seed_column(folder, reference):
    _forge(folder, "q-n20-s0", "q-n20-s1", 1)
    path = folder / "runs" / "q-n20-s1.toml"
    data = (folder / "runs" / "q-n20-s1.parquet").read_bytes()
    run = results.RunId("q", 20, 1, ())
    forged = results.binding(run, tiny().run_digest(), data)
    path.write_text("\n".join(f'binding = "{forged}"' if line.startswith("binding =") else line
                              for line in path.read_text().splitlines()) + "\n")
    result, notices = rerun(folder)
    assert result.damaged == 1 and "seed = 0, not 1" in notices[0]
    pd.testing.assert_frame_equal(result.episodes, reference.episodes)


def test_a_record_binds_its_file_to_the_run_and_scenario(reference):
    info = tomllib.loads((reference.out / "runs" / "dl-n20-s2.toml").read_text())
    data = (reference.out / "runs" / "dl-n20-s2.parquet").read_bytes()
    assert info["bytes"] == len(data)
    assert info["binding"] == hashlib.sha256(f"dl-n20-s2\n{tiny().run_digest()}\n".encode() + data).hexdigest()


def test_a_refused_results_folder_leaves_no_parent_folder_behind(tmp_path):
    out = tmp_path / "a" / "b" / ("x" * 300)  # too long a file name for the file system
    with pytest.raises(OutputError, match="cannot create the results folder"):
        study(out)
    assert list(tmp_path.iterdir()) == []


def test_plot_reads_no_fifo_or_device_as_the_episode_table(folder):
    import signal

    (folder / "episodes.parquet").unlink()
    os.mkfifo(folder / "episodes.parquet")
    _alarm(60)
    try:
        with pytest.raises(ScenarioError, match="FIFO"):
            results.read_results(folder)
    finally:
        signal.alarm(0)
    (folder / "episodes.parquet").unlink()
    (folder / "episodes.parquet").symlink_to("/dev/zero")
    with pytest.raises(ScenarioError, match="symbolic link"):
        results.read_results(folder)


# --------------------------------------------------------------------------- 11. the file format (issue 26)


def test_pandas_opens_the_episode_table_in_one_line_and_it_is_the_study_table(reference):
    episodes = pd.read_parquet(reference.out / "episodes.parquet")
    pd.testing.assert_frame_equal(episodes, reference.episodes)
    assert episodes["drivers"].dtype == "int64" and episodes["global_reward"].dtype == "float64"


def test_export_writes_the_csv_of_earlier_versions_byte_for_byte(folder, reference):
    # Earlier versions wrote each run's table.to_csv(index=False) and episodes.csv as their concatenation.
    runs = sorted(results.ResultStore(folder, tiny()).planned(), key=lambda r: (r.algorithm, r.drivers, r.point, r.seed))
    texts = [pd.read_parquet(folder / "runs" / f"{run.stem}.parquet").to_csv(index=False) for run in runs]
    before = texts[0].partition("\n")[0] + "\n" + "".join(text.partition("\n")[2] for text in texts)
    path = results.export_csv(folder)
    assert path == folder / "episodes.csv" and path.read_text() == before
    assert pd.read_csv(path).equals(pd.read_csv(io.StringIO(reference.episodes.to_csv(index=False))))


def test_export_refuses_a_folder_this_tool_did_not_write(tmp_path):
    (tmp_path / "episodes.parquet").write_bytes(b"mine")
    with pytest.raises(ScenarioError, match="not a quicr-traffic results directory"):
        results.export_csv(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episodes.parquet"]


def test_an_exported_csv_is_removed_when_the_tables_change(folder):
    results.export_csv(folder)
    for suffix in (".parquet", ".toml"):
        (folder / "runs" / f"q-n20-s2{suffix}").unlink()
    result, _ = rerun(folder)
    assert result.computed == 1 and not (folder / "episodes.csv").exists()


def test_a_run_in_the_csv_of_an_earlier_version_is_recomputed(folder, reference):
    run = folder / "runs" / "dl-n20-s1"
    table = pd.read_parquet(run.with_suffix(".parquet"))
    data = table.to_csv(index=False).encode()
    run.with_suffix(".parquet").unlink()
    run.with_suffix(".csv").write_bytes(data)
    lines = [line for line in run.with_suffix(".toml").read_text().splitlines() if not line.startswith("format =")]
    lines = [f'sha256 = "{hashlib.sha256(data).hexdigest()}"' if line.startswith("sha256 =") else
             f"bytes = {len(data)}" if line.startswith("bytes =") else line for line in lines]
    run.with_suffix(".toml").write_text("\n".join(lines) + "\n")
    result, notices = rerun(folder)
    assert (result.computed, result.damaged) == (1, 1)
    assert notices == ["dl-n20-s1: dl-n20-s1.csv is the CSV of an earlier version; recomputing it"]
    pd.testing.assert_frame_equal(result.episodes, reference.episodes)
    assert not run.with_suffix(".csv").exists() and run.with_suffix(".parquet").is_file()


def test_plot_and_analyze_read_the_episode_table_of_an_earlier_version(folder, reference):
    results.export_csv(folder)
    (folder / "episodes.parquet").unlink()
    episodes, summary = results.read_results(folder)
    pd.testing.assert_frame_equal(episodes, pd.read_csv(folder / "episodes.csv"))
    assert len(episodes) == len(reference.episodes)


def test_a_forged_episode_table_is_refused_as_before(folder):
    table = pd.read_parquet(folder / "episodes.parquet")
    table["seed"] = table["seed"].astype(float) + 0.5
    table.to_parquet(folder / "episodes.parquet")
    with pytest.raises(ScenarioError, match="episodes.parquet's seed column holds values that are not whole"):
        results.read_results(folder)
    (folder / "episodes.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(ScenarioError, match="episodes.parquet: is not a readable table"):
        results.read_results(folder)


def test_config_toml_names_the_command_that_resumes_its_folder(tmp_path):
    # "# Rerun: quicr-traffic run DIR/config.toml" wrote a new folder named after the scenario.
    s = sio.with_overrides(sio.builtin("traffic_50"), seeds=1, episodes=2, algorithms=("quicr",))
    out = tmp_path / "mine"
    study(out, s)
    rerun = (out / "config.toml").read_text().splitlines()[1]
    assert rerun == f"# Rerun (resumes this folder): quicr-traffic run {out.resolve() / 'config.toml'} --out {out.resolve()}"
