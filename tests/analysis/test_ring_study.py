"""The ring study's own plumbing (its SUMO parts are exercised in tests/sumo)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis.ring_study import END, START, insert, random_allocations


def test_random_allocations_span_spread_to_concentrated_and_sum_to_the_drivers() -> None:
    allocs = random_allocations(50, 9, 20, np.random.default_rng(3))
    assert allocs.shape == (20, 9) and (allocs.sum(axis=1) == 50).all() and allocs.min() >= 0
    # Concentration 0.1 piles drivers on few lanes; concentration 10 spreads them.
    assert allocs[0::5].max(axis=1).mean() > allocs[4::5].max(axis=1).mean()


def test_insert_puts_the_section_after_section_4_then_replaces_it(tmp_path: Path) -> None:
    report = tmp_path / "REPORT.md"
    report.write_text("# R\n\n## 4. SUMO\n\ntext\n\n## 5. Tragedy\n\nsad\n")
    insert(report, f"{START}\n## 4.5 Ring\n\nfirst\n{END}\n")
    text = report.read_text()
    assert text.index("## 4. SUMO") < text.index("first") < text.index("## 5. Tragedy")
    insert(report, f"{START}\n## 4.5 Ring\n\nsecond\n{END}\n")
    text = report.read_text()
    assert "first" not in text and text.count(START) == 1 and text.index("second") < text.index("## 5.")
    assert text.endswith("## 5. Tragedy\n\nsad\n")
