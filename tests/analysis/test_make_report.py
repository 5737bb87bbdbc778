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
    for heading in ("## 1. Seed Fig. 8", "## 2. Seed Fig. 9", "## 3. Seed Fig. 10", "## 4. The same on SUMO",
                    "## 5. The Tragedy of the Commons", "## 6. Alignment and sensitivity", "## 7. Performance",
                    "## 8. The grid world"):
        assert heading in report
    assert "mode: quick" in report
    figures = re.findall(r"\]\((figures/[^)]+\.png)\)", report)
    assert len(figures) >= 11
    for figure in figures:
        assert (out / figure).stat().st_size > 5000, figure
    verdicts = re.findall(r"\*\*(reproduced|partly|not reproduced)\*\*", report)
    assert len(verdicts) >= 20  # every claim table got a verdict
    # Alignment is measured, and QUICR's is exact on both models.
    rows = [line for line in report.splitlines() if re.match(r"\| (abstract|sumo) \| quicr \| 1\.000 \| 1\.000 \|", line)]
    assert len(rows) == 2
    # The price of anarchy was computed from best-response dynamics.
    anarchy = re.search(r"price of anarchy G\* / G\(worst NE\) \| ([0-9.]+)", report)
    assert anarchy and float(anarchy.group(1)) >= 1.0
    # The header names the software and the machine.
    assert "numpy " in report and "numba " in report and "eclipse-sumo " in report and "cores)" in report


def test_markdown_table_prints_whole_columns_as_integers_and_others_at_full_precision() -> None:
    import pandas as pd

    from analysis.make_report import markdown_table

    frame = pd.DataFrame({"episodes": [0.0, 9.0, 40.0], "performance": [1.0, 0.9371, 9.0], "name": ["a", "b", "c"]})
    lines = markdown_table(frame).splitlines()
    assert lines[2] == "| 0 | 1.000 | a |"
    assert lines[3] == "| 9 | 0.937 | b |"
    assert lines[4] == "| 40 | 9.000 | c |"
