"""The rules study's quick section: it runs, states its budget and tests, and inserts before section 7."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis.rules_study import END, QUICK, RULE_ORDER, SCHEMES, START, insert, load, report_section, save


def test_quick_section_runs_and_reports_every_rule_and_scheme(tmp_path: Path) -> None:
    section = report_section(tmp_path, quick=True, workers=None)
    assert section.startswith(START) and section.rstrip().endswith(END)
    assert "Quick budget" in section and "sign-flip p" in section and "n = 2" in section
    for label in ("TD(0) Q", "Sarsa(0)", "Watkins Q(λ)", "Sarsa(λ)", "Monte Carlo", "QUICR", "DL", "local"):
        assert label in section
    assert (tmp_path / "figures" / "rules_study.png").stat().st_size > 10_000
    # The per-seed values are kept and reload as they were written.
    results = load(tmp_path / "data" / "rules" / "quick.npz")
    assert len(results["final"]) == len(QUICK.runs) * len(RULE_ORDER) * len(SCHEMES)
    for (n, rule, scheme), v in results["final"].items():
        seeds, _ = QUICK.runs[n]
        assert v.shape == (seeds,) and np.all((v > 0) & (v <= 1.0 + 1e-12))
        assert results["greedy"][n, rule, scheme].shape == (seeds,)


def test_save_and_load_round_trip(tmp_path: Path) -> None:
    results = {"final": {(50, "q", "quicr"): np.array([0.9, 0.8])}, "greedy": {(50, "q", "quicr"): np.array([1.0, 0.7])},
               "curves": {(50, "q", "quicr"): np.arange(4.0)}, "seconds": {50: 1.5}}
    save(results, tmp_path / "r.npz")
    back = load(tmp_path / "r.npz")
    assert back["seconds"] == {50: 1.5}
    for kind in ("final", "greedy", "curves"):
        assert np.array_equal(back[kind][50, "q", "quicr"], results[kind][50, "q", "quicr"])


def test_insert_goes_before_section_7_then_replaces(tmp_path: Path) -> None:
    report = tmp_path / "REPORT.md"
    report.write_text("# R\n\n## 6. Alignment\n\ntext\n\n## 7. Performance\n\nfast\n")
    insert(report, f"{START}\n## 6.5 Rules\n\nfirst\n{END}\n")
    text = report.read_text()
    assert text.index("## 6. Alignment") < text.index("first") < text.index("## 7. Performance")
    insert(report, f"{START}\n## 6.5 Rules\n\nsecond\n{END}\n")
    text = report.read_text()
    assert "first" not in text and text.count(START) == 1 and text.index("second") < text.index("## 7.")
    assert text.endswith("## 7. Performance\n\nfast\n")
