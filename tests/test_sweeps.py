"""Sweeps over epsilon, alpha and horizon: parsing, the product of runs, run identity,
determinism, tables, figures, and that an unswept scenario is exactly what it was."""

from __future__ import annotations

import dataclasses
import hashlib
import itertools

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic import plots
from quicr_traffic import scenario as sio
from quicr_traffic.errors import ConfigError, ScenarioError
from quicr_traffic.tables import axis_columns
from quicr_traffic.tasks import RunId
from quicr_traffic.experiment import estimate_memory, plan_tasks, planned_runs
from quicr_traffic.results import _RUN_FILE, ResultStore, expected_rows, export_csv, run_of
from quicr_traffic.study import run_study

BASE = """
name = "sweep"
[drivers]
count = [10]
[learning]
algorithms = ["q", "quicr"]
episodes = 20
seeds = 2
"""


def swept(**learning) -> sio.Scenario:
    """traffic_50, tiny (q and quicr, 10 drivers, 2 seeds, 20 episodes), with CLI-style overrides."""
    base = dataclasses.replace(sio.builtin("traffic_50"), name="sweep")
    values = {"seeds": 2, "episodes": 20, "drivers": (10,), "algorithms": ("q", "quicr")} | learning
    return sio.with_overrides(base, **values)


# --------------------------------------------------------------------------- parsing


def test_lists_in_the_scenario_are_sweep_axes_in_order():
    s = sio.loads(BASE.replace("seeds = 2", "seeds = 2\nepsilon = [0.05, 0.2]\nalpha = [0.5, 0.1, 0.3]")
                  + "[episode]\nhorizon = [4, 8]\n")
    assert s.axes() == {"epsilon": (0.05, 0.2), "alpha": (0.5, 0.1, 0.3), "horizon": (4, 8)}
    assert len(s.points()) == 2 * 3 * 2
    assert s.points()[0] == (("epsilon", 0.05), ("alpha", 0.5), ("horizon", 4))
    assert s.points()[-1] == (("epsilon", 0.2), ("alpha", 0.3), ("horizon", 8))
    # The resolved TOML keeps the lists and reads back to an equal scenario with the same digest.
    again = sio.loads(sio.to_toml(s))
    assert again == s and again.digest() == s.digest()


def test_a_list_of_one_value_is_that_value_with_the_same_digest():
    scalar = sio.loads(BASE.replace("seeds = 2", "seeds = 2\nepsilon = 0.1"))
    listed = sio.loads(BASE.replace("seeds = 2", "seeds = 2\nepsilon = [0.1]"))
    assert listed.learning.epsilon == 0.1 and listed.axes() == {} and listed.points() == [()]
    assert listed.digest() == scalar.digest() and listed.run_digest() == scalar.run_digest()


@pytest.mark.parametrize(
    ("line", "needles"),
    [("epsilon = []", ["[learning].epsilon", "non-empty list"]),
     ('epsilon = [0.1, "x"]', ["[learning].epsilon", "'x'"]),
     ("epsilon = [0.1, 1.5]", ["[learning].epsilon", "1.5", "[0, 1]"]),
     ("alpha = [0.5, 0.0]", ["[learning].alpha", "(0, 1]"]),
     ("alpha = [0.5, 0.5]", ["[learning].alpha", "distinct"]),
     ("alpha = [true, 0.5]", ["[learning].alpha", "True"])],
)
def test_bad_learning_lists_name_the_key_and_value(line, needles):
    with pytest.raises(ScenarioError) as err:
        sio.loads(BASE.replace("seeds = 2", f"seeds = 2\n{line}"))
    for needle in needles:
        assert needle in str(err.value)


@pytest.mark.parametrize(
    ("table", "needles"),
    [("[episode]\nhorizon = [4, 0]\n", ["[episode].horizon", "0", ">= 1"]),
     ("[episode]\nhorizon = [4, 4.5]\n", ["[episode].horizon", "4.5", "an integer"]),
     ("[episode]\nhorizon = [4, 4]\n", ["[episode].horizon", "distinct"]),
     ('[episode]\nkind = "single-step"\nhorizon = [1, 2]\n', ["[episode].horizon", "single-step"])],
)
def test_bad_horizon_lists_name_the_key(table, needles):
    with pytest.raises(ScenarioError) as err:
        sio.loads(BASE + table)
    for needle in needles:
        assert needle in str(err.value)


def test_gridworld_refuses_a_horizon_override_and_sweeps_epsilon():
    grid = sio.builtin("grid_edge_40")
    with pytest.raises(ScenarioError, match=r"--horizon.*\[grid\]\.horizon"):
        sio.with_overrides(grid, horizon=(4, 8))
    assert sio.with_overrides(grid, epsilon=(0.05, 0.1)).axes() == {"epsilon": (0.05, 0.1)}


def test_a_swept_scenario_refuses_the_scalar_accessors_and_at_checks_its_point():
    s = swept(epsilon=(0.05, 0.2), horizon=(4, 8))
    with pytest.raises(ConfigError, match="sweeps horizon"):
        s.problem(10)
    with pytest.raises(ConfigError, match="sweeps epsilon"):
        s.learning_config()
    with pytest.raises(ConfigError, match="swept axes"):
        s.at((("epsilon", 0.05),))
    with pytest.raises(ConfigError, match="0.3"):
        s.at((("epsilon", 0.3), ("horizon", 4)))
    point = s.at((("epsilon", 0.2), ("horizon", 8)))
    assert point.axes() == {} and point.problem(10).horizon == 8 and point.learning_config().epsilon == 0.2
    assert swept().at(()) == swept()


# --------------------------------------------------------------------------- the product of runs


def test_the_runs_are_the_product_of_every_axis_and_the_tasks_cover_them_once():
    s = swept(epsilon=(0.05, 0.2), alpha=(0.5, 0.1, 0.3), horizon=(4, 8), drivers=(10, 12))
    runs = planned_runs(s)
    assert len(runs) == 2 * 2 * 3 * 2 * 2 * 2  # algorithms x drivers x eps x alpha x horizon x seeds
    planned = [run for task in plan_tasks(s, workers=3) for run in task.runs]
    assert len(planned) == len(set(planned)) and set(planned) == runs
    # A resumed study plans only what is pending, down to single points.
    pending = {run for run in runs if run.point[0] == ("epsilon", 0.2) and run.seed == 1}
    assert {run for task in plan_tasks(s, pending=pending) for run in task.runs} == pending


def test_memory_is_estimated_at_the_longest_horizon():
    # One seed, so that every study cuts the same seed blocks.
    short, long = swept(horizon=(4,), seeds=1), swept(horizon=(12,), seeds=1)
    both = swept(horizon=(4, 12), seeds=1)
    assert estimate_memory(both, workers=1).per_worker == estimate_memory(long, workers=1).per_worker
    assert estimate_memory(both, workers=1).per_worker > estimate_memory(short, workers=1).per_worker


# --------------------------------------------------------------------------- run identity


def test_unswept_stems_are_unchanged_and_swept_stems_carry_the_point():
    assert RunId("quicr", 50, 3).stem == "quicr-n50-s3"
    point = (("epsilon", 0.1), ("alpha", 0.5), ("horizon", 8))
    assert RunId("per_driver", 50, 3, point).stem == "per_driver-n50-eps0.1-alpha0.5-T8-s3"
    assert RunId("q", 50, 0, (("alpha", 1e-05),)).stem == "q-n50-alpha1e-05-s0"
    for run in (RunId("quicr", 50, 3), RunId("per_driver", 50, 3, point), RunId("q", 50, 0, (("alpha", 1e-05),))):
        for suffix in (".parquet", ".csv", ".toml", ".q.npz"):
            assert run_of(_RUN_FILE.match(run.stem + suffix)) == run


@settings(max_examples=200, deadline=None)
@given(
    epsilon=st.one_of(st.none(), st.floats(0.0, 1.0)),
    alpha=st.one_of(st.none(), st.floats(0.0, 1.0, exclude_min=True)),
    horizon=st.one_of(st.none(), st.integers(1, 10_000)),
    seed=st.integers(0, 10**6),
)
def test_every_stem_reads_back_to_its_run(epsilon, alpha, horizon, seed):
    point = tuple((axis, value) for axis, value in (("epsilon", epsilon), ("alpha", alpha), ("horizon", horizon))
                  if value is not None)
    run = RunId("quicr", 40, seed, point)
    assert run_of(_RUN_FILE.match(f"{run.stem}.csv")) == run


#: Digests of the built-in scenarios as written before sweeps existed (location-independent ones:
#: the calibrated rings hold an absolute table path). Every folder of these must stay valid.
DIGESTS_BEFORE_SWEEPS = {
    "traffic_50": ("d084743076030a72", "ba84a8c4ac17a083"),
    "traffic_scaling": ("0a5033a83a167c97", "cf2a4c2b15a262c0"),
    "single_step": ("badcdff1ef47f068", "7023839453246360"),
    "sumo_highway": ("37eea7e34d6013b3", "8f2b94afdebdc643"),
    "grid_edge_40": ("d8ee977b155a947c", "0a57149e5aa19ac0"),
    "grid_random_scaling": ("6eb1d5dc9b082ffc", "b42cc7da2aae6d6f"),
}


@pytest.mark.parametrize("name", sorted(DIGESTS_BEFORE_SWEEPS))
def test_unswept_builtins_keep_their_digests(name):
    s = sio.builtin(name)
    assert (s.run_digest(), s.study_digest()) == DIGESTS_BEFORE_SWEEPS[name]
    assert s.points() == [()]


def test_an_unswept_study_writes_the_files_it_wrote_before_sweeps(tmp_path):
    """Same run files, same bytes: sha256 prefixes of an unswept study's files
    (traffic_50, q and quicr, 10 and 12 drivers, 2 seeds, 20 episodes). First measured with the
    code before sweeps existed; re-measured once when the abstract model's random stream was
    redefined (counter-based SplitMix64, quicr_traffic/streams.py), with the sweep code unchanged.
    ``summary.csv`` alone was re-measured when its peak and episodes to 90 % took the report's
    definitions (quicr_traffic.curves; tests/test_summary.py): its other columns are what the code
    before wrote from the same episodes (checked then against it; ``kept`` is their digest)."""
    before = {
        "q-n10-s0.csv": "2a8e405269104ba8", "q-n10-s1.csv": "fd13a167f66f868b",
        "q-n12-s0.csv": "325f86a5cf32f0f4", "q-n12-s1.csv": "ac4f5292f3788f45",
        "quicr-n10-s0.csv": "35cc08c11f40ad14", "quicr-n10-s1.csv": "a7b4a411dacd51b0",
        "quicr-n12-s0.csv": "0e4e3dc3b760a0c5", "quicr-n12-s1.csv": "e2b9a0da1140d496",
        "episodes.csv": "8be5b4400fdb299f", "summary.csv": "3a42638776c3ff4f",
    }
    kept = "5920b40c74f8f580"  # summary.csv without peak_performance, peak_episode, episodes_to_90_*, reached_90
    s = swept(drivers=(10, 12))
    out = tmp_path / "out"
    run_study(s, out, workers=1, plots=False, progress=False)
    # The files are Parquet now (issue 26); their tables as CSV are the bytes the CSV files held.
    written = {path.with_suffix(".csv").name: pd.read_parquet(path).to_csv(index=False).encode()
               for path in (out / "runs").glob("*.parquet")}
    written |= {"episodes.csv": export_csv(out).read_bytes(), "summary.csv": (out / "summary.csv").read_bytes()}
    assert {name: hashlib.sha256(data).hexdigest()[:16] for name, data in written.items()} == before
    summary = pd.read_csv(out / "summary.csv")
    curves = ["peak_performance", "peak_episode", "episodes_to_90_median", "reached_90"]
    other = summary.drop(columns=curves).to_csv(index=False).encode()
    assert hashlib.sha256(other).hexdigest()[:16] == kept


# --------------------------------------------------------------------------- studies


@pytest.fixture(scope="module")
def sweep_study(tmp_path_factory):
    """A 2 x 2 epsilon x alpha sweep with greedy evaluation, run once for the tests below."""
    s = swept(epsilon=(0.05, 0.3), alpha=(0.5, 0.1))
    s = dataclasses.replace(s, learning=dataclasses.replace(s.learning, eval_every=10, eval_episodes=2))
    out = tmp_path_factory.mktemp("sweep") / "out"
    result = run_study(s, out, workers=1, plots=True, progress=False)
    return s, out, result


def test_a_sweep_writes_one_run_per_point_and_its_axes_as_columns(sweep_study):
    s, out, result = sweep_study
    assert result.computed == 16 and result.failed == 0
    names = sorted(p.name for p in (out / "runs").glob("*.parquet"))
    assert names[0] == "q-n10-eps0.05-alpha0.1-s0.parquet" and len(names) == 16
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert list(episodes.columns[:6]) == ["model", "algorithm", "drivers", "epsilon", "alpha", "seed"]
    assert axis_columns(episodes) == ["epsilon", "alpha"]
    combos = episodes[["algorithm", "epsilon", "alpha", "seed"]].drop_duplicates()
    assert len(combos) == 16
    # Evaluation rows carry the point too, and every run has its expected rows.
    assert set(episodes.groupby(["algorithm", "epsilon", "alpha", "seed"]).size()) == {expected_rows(s)}
    evals = episodes[episodes["phase"] == "eval"]
    assert evals["epsilon"].notna().all() and set(evals["epsilon"]) == {0.05, 0.3}
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 8 and list(summary.columns[:5]) == ["model", "algorithm", "drivers", "epsilon", "alpha"]
    assert summary["greedy_final_mean"].notna().all()


def test_a_sweep_resumes_without_recomputing(sweep_study):
    s, out, _ = sweep_study
    again = run_study(s, out, workers=1, plots=False, progress=False)
    assert again.computed == 0 and again.skipped == 16


def test_a_point_is_its_own_scalar_scenario_bit_for_bit(sweep_study, tmp_path):
    s, out, _ = sweep_study
    point = (("epsilon", 0.3), ("alpha", 0.1))
    alone = run_study(s.at(point), tmp_path / "alone", workers=1, plots=False, progress=False)
    ours = pd.read_parquet(out / "episodes.parquet")
    ours = ours[(ours["epsilon"] == 0.3) & (ours["alpha"] == 0.1)].drop(columns=["epsilon", "alpha"])
    theirs = alone.episodes.sort_values(["algorithm", "seed", "phase", "episode"]).reset_index(drop=True)
    ours = ours.sort_values(["algorithm", "seed", "phase", "episode"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(ours, theirs)


def test_points_have_independent_streams_that_do_not_depend_on_the_lists():
    s = swept(epsilon=(0.05, 0.3), alpha=(0.5, 0.1))
    seeds = {s.at(p).learning.seed for p in s.points()}
    assert len(seeds) == 4 and s.learning.seed not in seeds
    # A point's seed depends on its values only: reordered or extended lists keep it.
    other = swept(epsilon=(0.3, 0.1, 0.05), alpha=(0.1, 0.5))
    point = (("epsilon", 0.05), ("alpha", 0.5))
    assert other.at(point).learning.seed == s.at(point).learning.seed == sio.point_seed(0, point)
    assert swept(seed=1, epsilon=(0.05, 0.3), alpha=(0.5, 0.1)).at(point).learning.seed != s.at(point).learning.seed


def test_the_same_sweep_twice_gives_the_same_bytes(sweep_study, tmp_path):
    s, out, _ = sweep_study
    run_study(s, tmp_path / "again", workers=1, plots=False, progress=False)
    assert (tmp_path / "again" / "episodes.parquet").read_bytes() == (out / "episodes.parquet").read_bytes()


def test_a_horizon_sweep_runs_each_horizon(tmp_path):
    s = swept(horizon=(2, 5), algorithms=("quicr",), seeds=1, episodes=5)
    result = run_study(s, tmp_path / "out", workers=1, plots=False, progress=False)
    assert sorted(p.name for p in (tmp_path / "out" / "runs").glob("*.parquet")) == [
        "quicr-n10-T2-s0.parquet", "quicr-n10-T5-s0.parquet"]
    assert list(result.summary["horizon"]) == [2, 5]
    store = ResultStore(tmp_path / "out", s)
    with store:
        assert store.finished() == planned_runs(s)


def test_save_q_writes_the_points_policy(tmp_path):
    from quicr_traffic.policy import load_policy

    s = swept(horizon=(2, 3), algorithms=("quicr",), seeds=1, episodes=5)
    run_study(s, tmp_path / "out", workers=1, plots=False, progress=False, save_q=True)
    policy = load_policy(tmp_path / "out" / "runs" / "quicr-n10-T3-s0.q.npz")
    assert policy.problem.horizon == 3 and policy.q.shape[1] == 3


def test_a_swept_folder_is_another_study_than_the_unswept_one(tmp_path):
    run_study(swept(seeds=1, episodes=5), tmp_path / "out", workers=1, plots=False, progress=False)
    with pytest.raises(ScenarioError, match="different scenario"):
        run_study(swept(seeds=1, episodes=5, epsilon=(0.05, 0.1)), tmp_path / "out", workers=1, plots=False,
                  progress=False)


# --------------------------------------------------------------------------- figures


def test_the_sweep_figures_facet_by_point(sweep_study):
    _, out, _ = sweep_study
    assert (out / "learning_curves.png").is_file() and (out / "sweep.png").is_file()
    assert not (out / "scaling.png").exists()  # one driver count
    episodes, summary = pd.read_parquet(out / "episodes.parquet"), pd.read_csv(out / "summary.csv")
    curves = plots.learning_curves(episodes)
    titles = [ax.get_title() for ax in curves.axes if ax.get_visible()]
    assert len(titles) == 4 and "ε = 0.05, α = 0.1" in titles[0] and "ε = 0.3, α = 0.5" in titles[-1]
    assert curves.axes[0].get_subplotspec().get_gridspec().ncols == 2  # alpha across, epsilon down
    figure = plots.sweep(summary)
    shown = [ax for ax in figure.axes if ax.get_visible()]
    assert [ax.get_xlabel() for ax in shown] == ["exploration  ε"] * 2 + ["learning rate  α"] * 2
    assert "α = 0.1" in shown[0].get_title() and "ε = 0.05" in shown[2].get_title()
    assert len(shown[0].lines) >= 2  # one line per algorithm (plus error bars)


def test_scaling_facets_by_point_and_an_unswept_one_is_one_panel():
    rows = []
    for algorithm, drivers, epsilon in itertools.product(("q", "quicr"), (10, 20), (0.05, 0.2)):
        rows.append({"model": "abstract", "algorithm": algorithm, "drivers": drivers, "epsilon": epsilon,
                     "final_performance_mean": 0.5 + epsilon, "final_performance_std": 0.01})
    summary = pd.DataFrame(rows)
    figure = plots.scaling(summary)
    assert [ax.get_title() for ax in figure.axes] == ["ε = 0.05", "ε = 0.2"]
    assert np.allclose(figure.axes[1].lines[0].get_ydata(), [0.7, 0.7])
    flat = plots.scaling(summary[summary["epsilon"] == 0.05].drop(columns="epsilon"))
    assert len(flat.axes) == 1
    with pytest.raises(ValueError, match="no swept axis"):
        plots.sweep(summary.drop(columns="epsilon"))


def test_plot_and_analyze_work_on_a_swept_folder(sweep_study, tmp_path):
    import shutil

    from quicr_traffic.analyze import analyze, report_text

    _, out, _ = sweep_study
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    episodes, summary = pd.read_parquet(copy / "episodes.parquet"), pd.read_csv(copy / "summary.csv")
    written = {p.name for p in plots.standard_figures(episodes, summary, copy)}
    assert written == {"learning_curves.png", "sweep.png"}
    result = analyze(copy, starts=3, alignment_episodes=5)
    assert set(result.equilibria.groupby(["epsilon", "alpha"]).groups) == {(0.05, 0.5), (0.05, 0.1), (0.3, 0.5),
                                                                           (0.3, 0.1)}
    learned = result.equilibria.set_index(["epsilon", "alpha", "scheme"])["learned_final_G_over_G_star"]
    mine = summary.set_index(["epsilon", "alpha", "algorithm"])["final_performance_mean"]
    assert learned[(0.3, 0.1, "quicr")] == pytest.approx(mine[(0.3, 0.1, "quicr")])
    assert (copy / "analysis" / "occupancy-n10-eps0.3-alpha0.1.png").is_file()
    assert "10 drivers (ε = 0.3, α = 0.1)" in report_text(result)


def test_a_sumo_scenario_checks_each_horizon_of_its_sweep():
    s = sio.with_overrides(sio.builtin("sumo_highway"), horizon=(4, 8))
    assert s.axes() == {"horizon": (4, 8)} and s.at((("horizon", 4),)).sumo.config(s.drivers.count[0]).route


def test_an_unswept_study_draws_the_figures_it_drew_before(tmp_path):
    """No axis columns: one panel per driver count, titled by it alone as before sweeps, and no
    sweep.png (the pixels were compared once against the code before sweeps: byte-identical PNGs)."""
    result = run_study(swept(drivers=(10, 12), seeds=1, episodes=5), tmp_path / "out", workers=1, progress=False)
    assert sorted(p.name for p in (tmp_path / "out").glob("*.png")) == ["learning_curves.png", "scaling.png"]
    curves = plots.learning_curves(result.episodes)
    assert [ax.get_title() for ax in curves.axes if ax.get_visible()] == ["10 drivers", "12 drivers"]
    assert len(plots.scaling(result.summary).axes) == 1
