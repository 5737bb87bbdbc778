"""The report's grid-world section: its statistics and how it is put into an existing report."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.gridworld import HEADING, insert_section, t975, value_underfoot, welch_ci
from quicr_traffic.gridworld import GridProblem

REPORT = "# Title\n\n## 7. Performance\n\ntext\n\n## Appendix: the studies\n\nend\n"


def test_section_is_inserted_before_the_appendix_then_replaced_in_place() -> None:
    first = insert_section(REPORT, f"{HEADING}\n\nold numbers\n")
    assert first.index("## 7. Performance") < first.index(HEADING) < first.index("## Appendix")
    second = insert_section(first, f"{HEADING}\n\nnew numbers\n")
    assert "old numbers" not in second and "new numbers" in second
    assert second.count(HEADING) == 1 and second.endswith("end\n")
    assert second.replace(f"{HEADING}\n\nnew numbers\n\n", "") == REPORT


def test_t_quantiles_match_the_tables() -> None:
    # Student's t, 97.5 %: 2.571 (5 dof), 2.228 (10), 2.045 (29), 1.984 (100).
    for dof, table in ((5, 2.571), (10, 2.228), (29, 2.045), (100, 1.984)):
        assert t975(dof) == pytest.approx(table, abs=0.004)


def test_welch_interval_by_hand() -> None:
    a, b = np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.0, 0.0, 0.0])
    diff, lo, hi = welch_ci(a, b)
    # var(a)/3 = 1/3, dof = 2; t(2) from the expansion, then the half-width t * sqrt(1/3).
    assert diff == 2.0 and hi - diff == pytest.approx(diff - lo)
    assert hi - diff == pytest.approx(t975(2.0) * np.sqrt(1 / 3))


def test_value_underfoot_weights_values_by_visits() -> None:
    p = GridProblem(2, 1, 1, (0.0, 0.5, 1.0, 0.25))
    assert value_underfoot(p, np.array([0, 2, 1, 1])) == pytest.approx((2 * 0.5 + 1.0 + 0.25) / 4)
