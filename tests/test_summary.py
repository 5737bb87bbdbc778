"""``summary.csv``'s peak and episodes to 90 %: the report's definitions (quicr_traffic.curves), by hand."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from quicr_traffic.tables import curve_matrix, episode_table, summarize


def _table(performance: np.ndarray, algorithm: str = "quicr") -> pd.DataFrame:
    """An episode table with performance per (seed, episode) as given (G* = 1)."""
    return pd.concat([
        episode_table(model="abstract", algorithm=algorithm, drivers=4, seed=seed, global_reward=row,
                      optimum=np.ones_like(row), occupancy=np.zeros((row.size, 1), dtype=np.int64))
        for seed, row in enumerate(performance)
    ], ignore_index=True)


def test_peak_and_episodes_to_90_are_smoothed_and_a_censored_median() -> None:
    # 100 episodes: window 5. Seeds 0 and 1 play 1.0 from episode 10 on (their trailing mean of 5 first
    # reaches 0.9 at episode 14); seed 2 plays 0.5 throughout and never does (censored).
    performance = np.zeros((3, 100))
    performance[:2, 10:] = 1.0
    performance[2] = 0.5
    performance[0, 50] = 3.0  # one outlying episode: the raw seed-mean curve peaks at 1.5 there
    (row,) = summarize(_table(performance)).to_dict("records")
    # The seed-mean curve is 1/6, then 5/6, and 4.5/3 at episode 50; its trailing mean of 5 peaks on
    # episodes 50..54 (the first is reported):
    smooth_at_50 = (4 * (2.5 / 3) + (4.5 / 3)) / 5
    assert math.isclose(row["peak_performance"], smooth_at_50) and row["peak_episode"] == 50
    assert row["episodes_to_90_median"] == 14.0 and row["reached_90"] == 2
    # Half the seeds censored: the median is beyond the budget.
    (half,) = summarize(_table(performance[1:])).to_dict("records")
    assert math.isinf(half["episodes_to_90_median"]) and half["reached_90"] == 1


def test_the_summary_is_the_reports_curve_statistics() -> None:
    from analysis import curves

    rng = np.random.default_rng(0)
    performance = np.clip(np.linspace(0.5, 0.95, 300)[None, :] + rng.normal(0, 0.05, (6, 300)), 0, 1)
    episodes = _table(performance)
    (row,) = summarize(episodes).to_dict("records")
    stats = curves.curve_stats(episodes, "quicr")
    assert (row["peak_performance"], row["peak_episode"]) == (stats.peak, stats.peak_episode)
    assert row["episodes_to_90_median"] == curves.censored_median(stats.to_level)
    assert row["reached_90"] == int(np.isfinite(stats.to_level).sum())
    assert math.isclose(row["final_performance_mean"], stats.final_mean)


@pytest.mark.parametrize("case", ["whole", "negative zero", "shuffled", "a cell missing", "a NaN", "a pair twice",
                                  "a seed all NaN"])
def test_the_curve_matrix_is_pandas_pivot_bit_for_bit(case) -> None:
    rng = np.random.default_rng(5)
    performance = rng.random((3, 40))
    if case == "negative zero":
        performance[1, 4] = -0.0
    table = _table(performance)
    if case == "shuffled":
        table = table.sample(frac=1.0, random_state=2)
    elif case == "a cell missing":
        table = table.drop(index=7)
    elif case == "a NaN":
        table.loc[9, "performance"] = np.nan
    elif case == "a pair twice":
        table = pd.concat([table, table.iloc[[3]].assign(performance=0.25)], ignore_index=True)
    elif case == "a seed all NaN":
        table.loc[table["seed"] == 2, "performance"] = np.nan
    expected = table.pivot_table(index="seed", columns="episode", values="performance", aggfunc="mean").to_numpy()
    found = curve_matrix(table)
    assert found.shape == expected.shape
    assert np.array_equal(found.view(np.int64), expected.view(np.int64))  # every bit, NaN and the sign of 0 too
    if case == "negative zero":
        assert math.copysign(1.0, found[1, 4]) == -1.0  # pandas' mean of one -0.0 is -0.0


def test_the_trailing_means_of_a_matrix_are_each_rows_bit_for_bit() -> None:
    from quicr_traffic import curves

    rng = np.random.default_rng(11)
    for case in range(40):
        matrix = rng.random((int(rng.integers(1, 7)), int(rng.integers(1, 260)))) * 1.2
        if case % 3 == 0:
            matrix[rng.random(matrix.shape) < 0.05] = np.nan
        window = curves.window_size(matrix.shape[1]) if case % 2 else int(rng.integers(1, 20))
        expected = np.array([curves.trailing(row, window) for row in matrix])
        assert np.array_equal(curves.trailing_rows(matrix, window).view(np.int64), expected.view(np.int64))


def test_docs_cli_names_every_summary_column_and_no_other() -> None:
    """docs/cli.md's summary.csv entry names each column summarize can write, and only those."""
    import re
    from pathlib import Path

    performance = np.array([[0.5, 0.95, 0.95, 0.95, 0.95, 0.95], [0.4, 0.5, 0.6, 0.7, 0.8, 0.9]])
    train = _table(performance).assign(phase="train", epsilon=0.05, measured_utility=0.8, measured_optimum=1.0)
    greedy = train[train["episode"] == 5].assign(phase="eval")
    summary = summarize(pd.concat([train, greedy], ignore_index=True))
    assert {"greedy_after", "final_measured_mean", "epsilon"} <= set(summary.columns)

    text = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text(encoding="utf-8")
    entry = text.split("* `summary.csv`:", 1)[1].split("\n* `config.toml`:", 1)[0]
    # One sub-entry per group of columns: "  * `a`, `b` ("printed name", ...): what they hold".
    items = [" ".join(chunk.split()) for chunk in entry.split("\n\n", 1)[0].split("\n  * ")[1:]]
    heads = [re.match(r"((?:`\w+`, )*`\w+`)(?: \((.*?)\))?: ", item) for item in items]
    assert len(items) == 6 and all(heads), items
    named = {name for head in heads for name in re.findall(r"`(\w+)`", head.group(1))}
    # The swept axes are named as such ("each swept axis"), not one by one.
    assert named == set(summary.columns) - {"model", "algorithm", "drivers", "epsilon"}
    # And the names it gives the printed columns are the printed header's.
    from quicr_traffic.cli import _summary_text

    header = next(line for line in _summary_text(summary).splitlines() if line.startswith("model"))
    printed = [label for head in heads for label in re.findall(r'"([^"]+)"', head.group(2) or "")]
    assert {"final", "peak", "at", "to 90 % (median)", "greedy", "SUMO: measured/reference"} <= set(printed)
    assert all(label in header for label in printed), (printed, header)


def test_run_and_the_report_print_episodes_to_90_through_one_formatter() -> None:
    from analysis.curves import speed_text
    from quicr_traffic.cli import _to_90

    times = np.array([40.0, 56.0, 71.0, math.inf])
    row = {"episodes_to_90_median": 63.5, "episodes": 2000, "reached_90": 3, "seeds": 4}
    assert _to_90(row) == "64 (3/4)" and speed_text(times, 2000) == "64 (3/4 seeds reach it)"
    censored = np.array([40.0, math.inf, math.inf, math.inf])
    assert _to_90({**row, "episodes_to_90_median": math.inf, "reached_90": 1}) == "> 2000 (1/4)"
    assert speed_text(censored, 2000) == "> 2000 (1/4 seeds reach it)"
