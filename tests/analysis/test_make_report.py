"""The report pipeline end to end, in its quick mode (the CI-sized version of `python -m analysis`)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_quick_report_regenerates_every_section_figure_and_verdict(tmp_path: Path) -> None:
    out = tmp_path / "report"
    proc = subprocess.run(
        [sys.executable, "-m", "analysis", "--quick", "--skip-benchmarks", "--out", str(out)],
        cwd=REPO, capture_output=True, text=True, timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = (out / "REPORT.md").read_text()
    # Every heading, in the seed's order: alignment, the grid world, the traffic figures, SUMO, the games, appendix A.
    headings = ["## Scope", "### Definitions and verdict rules", "## 1. Alignment and sensitivity",
                "## 2. The grid world", "## 3. Seed Fig. 8", "## 4. Seed Fig. 9", "## 5. Seed Fig. 10",
                "## 6. The same on SUMO", "### 6.6 SUMO that teaches", "## 7. The Tragedy of the Commons",
                "## Appendix A. Performance", "### A.4 The grid-world kernel", "## Appendix B. The studies"]
    at = [report.index(heading) for heading in headings]
    assert at == sorted(at)
    assert "mode: quick" in report
    # SUMO teaches on the freeway: both reward sources, the placed-afresh score and the plain answer, withheld.
    freeway = report.split("### 6.6 SUMO that teaches", 1)[1].split("## 7.", 1)[0]
    assert "| SUMO's measurements | quicr |" in freeway and "| the model | quicr |" in freeway
    assert "placed afresh" in freeway and "selfish equilibrium of the model" in freeway
    assert "**Does QUICR's counterfactual help on SUMO's own objective?** **No verdict** (rule 1)" in freeway
    # A.4's wall seconds are the last pass's, said so (a resumed study reads "resumed, not timed" there, as in A.3).
    assert "| study | runs | wall seconds (the last pass) | workers | computed in one go |" in report
    # The ring's rankings come in the order the networks were run, whatever the string hashing of this process.
    assert report.index("- ring, 50 drivers: ranked by") < report.index("- ring, 500 drivers: ranked by")
    assert "reproduced**" not in report.split("## Appendix A.")[0]  # "consistent with", not "reproduced"
    figures = re.findall(r"\]\((figures/[^)]+\.png)\)", report)
    assert len(figures) >= 13
    for figure in figures:
        assert (out / figure).stat().st_size > 5000, figure
    # Quick budgets are below the rules' minimum: every traffic claim gets "no verdict", and says so.
    verdicts = re.findall(r"\*\*(consistent|partly consistent|not consistent|no verdict)\*\*", report)
    assert len(verdicts) >= 20
    assert "1. A verdict needs at least 10 seeds" in report  # the rules are printed
    # Paired statistics are stated with n, the test and the interval.
    assert re.search(r"95 % CI \[[-+]\d\.\d+, [-+]\d\.\d+\], sign-flip p = [0-9.e-]+, n = \d+", report)
    # QUICR's alignment is an identity, and said to be.
    assert "is an identity here, not a measurement" in report
    assert re.search(r"\| q \| quicr \| 1\.000 \[1\.000, 1\.000\]", report)
    # The equilibria of every game, with a price of anarchy.
    for game in ("global", "local", "per_driver", "quicr", "dl"):
        assert re.search(rf"\| {game} \| \d+ \| \d+ \| [0-9.]+ \| [0-9.]+ \| [0-9.]+ \|", report), game
    local = re.search(r"\| local \| \d+ \| \d+ \| ([0-9.]+) \| [0-9.]+ \| ([0-9.]+) \|", report)
    assert float(local.group(2)) > 2.0  # the local game's tragedy
    # DL's single-step counterfactual, side by side.
    assert "fixed road 0 (action 0 read as road 0)" in report and "start road (built-in `dl`: action 0 read as stay)" in report
    # The header names the software and the machine; every section is marked for --only.
    assert "numpy " in report and "numba " in report and "eclipse-sumo " in report and "cores)" in report
    for key in ("scope", "fig8", "scaling", "single", "sumo", "ring", "freeway", "tragedy", "alignment", "gridworld",
                "appendix"):
        assert f"<!-- section:{key} -->" in report and f"<!-- /section:{key} -->" in report, key

    # --only rebuilds one section in place and keeps the others, bit for bit.
    before = report
    proc = subprocess.run(
        [sys.executable, "-m", "analysis", "--quick", "--skip-benchmarks", "--out", str(out), "--only", "scope"],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    after = (out / "REPORT.md").read_text()
    from analysis.make_report import split_sections

    old, new = split_sections(before), split_sections(after)
    assert old.keys() == new.keys()
    for key in old:
        if key not in ("scope", "appendix"):
            assert new[key] == old[key], key


def test_sections_are_replaced_in_place_and_kept_in_order() -> None:
    from analysis.make_report import ORDER, assemble, split_sections

    first = assemble("", {"fig8": "## 1. one\n", "scope": "# Title\n", "tragedy": "## 5. five\n"})
    assert first.index("# Title") < first.index("## 1. one") < first.index("## 5. five")
    second = assemble(first, {"fig8": "## 1. new\n"})
    assert "## 1. one" not in second and "## 1. new" in second
    assert split_sections(second)["tragedy"] == split_sections(first)["tragedy"]
    # The verdicts are rebuilt at every assembly: at a glance right after the scope, every row at the end.
    assert list(split_sections(second)) == (["scope", "verdicts"] + [k for k in ORDER if k in ("fig8", "tragedy")]
                                            + ["claim_rows"])


def test_a_report_without_markers_keeps_its_ring_benchmark_and_grid_sections() -> None:
    from analysis import gridworld
    from analysis.make_report import assemble, split_sections
    from analysis.ring_study import END, START

    legacy = (f"# Old\n\n## 4. SUMO\n\nold\n\n{START}\n### 4.5 ring\n\nring text\n{END}\n\n"
              "## 7. Performance of the software\n\n### 7.1 Core\n\nbench\n\n### 7.3 Time\n\nt\n\n"
              f"{gridworld.HEADING}\n\ngrid text\n\n## Appendix: the studies\n\nend\n")
    sections = split_sections(assemble(legacy, {"scope": "# New\n"}))
    assert "ring text" in sections["ring"] and START in sections["ring"] and END in sections["ring"]
    assert "grid text" in sections["gridworld"] and "Appendix" not in sections["gridworld"]
    assert "bench" in sections["benchmarks"] and "7.3" not in sections["benchmarks"]
    assert "old" not in "".join(sections.values())


def test_markdown_table_prints_whole_columns_as_integers_and_others_at_full_precision() -> None:
    import pandas as pd

    from analysis.text import markdown_table

    frame = pd.DataFrame({"episodes": [0.0, 9.0, 40.0], "performance": [1.0, 0.9371, 9.0], "name": ["a", "b", "c"]})
    lines = markdown_table(frame).splitlines()
    assert lines[2] == "| 0 | 1.000 | a |"
    assert lines[3] == "| 9 | 0.937 | b |"
    assert lines[4] == "| 40 | 9.000 | c |"


def test_the_outline_numbers_every_section_in_the_order_the_report_assembles_them() -> None:
    from analysis.make_report import ORDER
    from analysis.outline import NUMBER, title

    numbered = [k for k in ORDER if k != "scope"]
    assert set(numbered) == set(NUMBER)

    def key(number: str) -> tuple:
        # "6.5" -> (0, 6, 5); letters ("A.3") after every digit: appendices come last.
        head, *rest = number.split(".")
        return (1, head, *map(int, rest)) if head.isalpha() else (0, int(head), *map(int, rest))

    assert [NUMBER[k] for k in numbered] == sorted((NUMBER[k] for k in numbered), key=key)
    assert title("fig8", "Seed Fig. 8") == "## 3. Seed Fig. 8" and title("benchmarks", "Speed") == "## Appendix A. Speed"
