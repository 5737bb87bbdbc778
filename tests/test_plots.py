"""Figures: what they show, read back from the matplotlib objects."""

from __future__ import annotations

import pandas as pd
import pytest

pytest.importorskip("matplotlib")


def _episodes(model: str, algorithms: tuple[str, ...]) -> pd.DataFrame:
    return pd.DataFrame([{"model": model, "drivers": 50, "algorithm": a, "seed": s, "episode": e,
                          "performance": 0.5 + 0.01 * e, "kind": "train"}
                         for a in algorithms for s in (0, 1) for e in range(4)])


def test_the_learning_curves_legend_names_a_learner_that_runs_in_a_later_panel_only():
    from quicr_traffic import plots

    # Two panels in sorted order: the second adds per_driver, which the first lacks.
    episodes = pd.concat([_episodes("a: taught by the model", ("q", "quicr")),
                          _episodes("b: taught by SUMO", ("q", "quicr", "per_driver"))])
    fig = plots.learning_curves(episodes, window=1)
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert sorted(labels) == sorted({plots.LABELS.get(a, a) for a in ("q", "quicr", "per_driver")})
    assert len(labels) == 3  # one entry per learner, not one per panel


@pytest.mark.parametrize(("model", "label"), [("gridworld", "performance  G / bound"),
                                              ("sumo", "lane model's  G / G*"),
                                              ("abstract", "performance  G / G*")])
def test_the_learning_curves_say_what_performance_is_divided_by_and_tick_whole_episodes(model, label):
    from quicr_traffic import plots

    fig = plots.learning_curves(_episodes(model, ("quicr",)), window=1)
    (ax,) = [a for a in fig.axes if a.get_visible()]
    assert ax.get_ylabel() == label
    fig.canvas.draw()
    ticks = [t for t in ax.get_xticks() if ax.get_xlim()[0] <= t <= ax.get_xlim()[1]]
    assert ticks and all(float(t).is_integer() for t in ticks)  # 4 episodes: no tick at 0.5


def test_the_scaling_figure_labels_the_grid_worlds_score_as_over_its_bound():
    from quicr_traffic import plots

    summary = pd.DataFrame([{"model": "gridworld", "algorithm": "quicr", "drivers": n, "final_performance_mean": 0.8,
                             "final_performance_std": 0.01} for n in (40, 100)])
    fig = plots.scaling(summary)
    assert fig.axes[0].get_ylabel() == "final performance  G / bound"


def test_the_learning_curves_state_their_smoothing():
    from quicr_traffic import plots

    fig = plots.learning_curves(_episodes("abstract", ("quicr",)), window=3)
    assert fig.axes[0].get_xlabel() == "episode  (trailing mean over 3 episodes)"
    # The default window of a 4-episode run: at least 5.
    assert plots.learning_curves(_episodes("abstract", ("quicr",))).axes[0].get_xlabel().endswith("over 5 episodes)")
