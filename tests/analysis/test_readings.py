"""The sections' readings: each interpretive clause printed only where its numbers bear it out."""

from __future__ import annotations


def test_the_alignment_reading_follows_the_numbers() -> None:
    import pandas as pd

    from analysis.sections.alignment import through_time_reading

    def pooled(dl: list[float], local: list[float]) -> pd.DataFrame:
        return pd.DataFrame([{"scheme": scheme, "step": t, "alignment": a}
                             for scheme, values in (("dl", dl), ("local", local)) for t, a in enumerate(values)])

    seen = through_time_reading(pooled([0.47, 0.46, 1.0], [0.46, 0.47, 0.48]))
    assert "DL is aligned at the last step (1.000) and not before it (0.460–0.470)" in seen
    assert "Local is not aligned at any step" in seen
    # Had DL been aligned throughout, the reading would say so, not repeat the seed's argument.
    other = through_time_reading(pooled([0.95, 0.97, 1.0], [0.46, 0.95, 0.48]))
    assert "DL is aligned at every step" in other and "Sec. 3.4" not in other
    assert "Local's alignment is 0.460–0.950 before the last step and 0.480 at it" in other


def test_the_tragedy_cites_the_unweighted_cells_of_the_robustness_grid(tmp_path) -> None:
    import pandas as pd

    from analysis.sections.tragedy import unweighted_tragedy

    assert unweighted_tragedy(tmp_path / "absent.csv") == ""
    cells = pd.DataFrame({"roads": ["unweighted"] * 3 + ["default"] * 2, "drivers": [50, 50, 500, 50, 50],
                          "local_falls": [True, False, True, True, True]})
    cells.to_csv(tmp_path / "summary.csv", index=False)
    text = unweighted_tragedy(tmp_path / "summary.csv")
    assert ("in 1 of 2 cells at 50 drivers; 1 of 1 cells at 500 drivers (on the default, weighted roads: 2 of 2 cells "
            "at 50 drivers)") in text
    assert "does not need drivers overusing high-weight roads" in text
    cells.assign(local_falls=[False, False, False, True, True]).to_csv(tmp_path / "summary.csv", index=False)
    assert "Without weights the Tragedy does not appear" in unweighted_tragedy(tmp_path / "summary.csv")
