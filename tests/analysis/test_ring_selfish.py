"""The ring's selfish-lead tests: the smoothed table and the gated reading."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis import ring_selfish


def test_the_smoothed_table_spreads_each_step_and_stays_non_increasing() -> None:
    # One lane with a single step of 6 m/s at k = 5: a 3-vehicle average spreads it over k = 4..6.
    table = pd.DataFrame({"drivers": 50, "lane": 0, "k": np.arange(10), "speed": [10.0] * 5 + [4.0] * 5})
    smooth = ring_selfish.smoothed_table(table, window=3)
    assert smooth["speed"].tolist() == pytest.approx([10, 10, 10, 10, 8, 6, 4, 4, 4, 4])
    shipped = pd.read_csv(ring_selfish.CALIBRATION)
    for _, lane in ring_selfish.smoothed_table(shipped).groupby("lane"):
        assert (np.diff(lane.sort_values("k")["speed"].to_numpy()) <= 1e-12).all()
    with pytest.raises(ValueError, match="window"):
        ring_selfish.smoothed_table(table, window=4)


def _values(final_gap: float, greedy_gap: float) -> pd.DataFrame:
    """10 seeds whose per_driver − QUICR differences are the given gaps, with a little seed-to-seed noise."""
    noise = 0.002 * np.sin(np.arange(10))
    index = pd.MultiIndex.from_product([["per_driver", "quicr"], range(10)], names=["algorithm", "seed"])
    final = np.concatenate([0.90 + final_gap + noise, np.full(10, 0.90)])
    greedy = np.concatenate([0.94 + greedy_gap + noise, np.full(10, 0.94)])
    return pd.DataFrame({"final": final, "greedy": greedy}, index=index)


def test_the_reading_says_what_the_paired_tests_say() -> None:
    text = " ".join(ring_selfish.reading({"isotonic": _values(0.02, -0.01), "smoothed": _values(0.02, -0.01)}))
    assert "do not explain the lead" in text and "per_driver ends below QUICR" in text
    gone = " ".join(ring_selfish.reading({"isotonic": _values(0.02, 0.01), "smoothed": _values(0.0, 0.0)}))
    assert "the lead is gone" in gone and "the lead is in the learned policies" in gone
    none = " ".join(ring_selfish.reading({"isotonic": _values(0.0, 0.0), "smoothed": _values(0.0, 0.0)}))
    assert "no lead to explain" in none
