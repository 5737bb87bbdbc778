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
