"""The report's outline: every section's number, in the seed's order, with the software's speed in an appendix.

The seed runs Sec. 3 (QUICR, alignment and sensitivity, Fig. 1), Sec. 4 (the grid world, Figs. 2-7),
then Secs. 5-6 (traffic, Figs. 8-10); the report follows it, then puts SUMO, the reward games, the
robustness grid and the learning rules after the seed's own figures, and the benchmarks and study
timings in appendix A. Every heading and every cross-reference of ``analysis/`` takes its number from
:data:`NUMBER`, so the order changes here only.
"""

from __future__ import annotations

#: Section key (``python -m analysis --only KEY``) -> its number in the report.
NUMBER = {
    "alignment": "1",
    "gridworld": "2",
    "fig8": "3",
    "scaling": "4",
    "single": "5",
    "sumo": "6",
    "ring": "6.5",
    "freeway": "6.6",
    "tragedy": "7",
    "robustness": "8",
    "rules": "9",
    "benchmarks": "A",
    "timings": "A.3",
    "grid_speed": "A.4",
    "appendix": "B",
}


def number(key: str, sub: int | None = None) -> str:
    """The number of section ``key`` (``"6"``), or of its ``sub``-th subsection (``"6.1"``)."""
    return NUMBER[key] + (f".{sub}" if sub is not None else "")


def title(key: str, text: str) -> str:
    """A top-level heading: ``## 3. Seed Fig. 8: …``, or ``## Appendix A. …`` for a lettered section."""
    n = NUMBER[key]
    return f"## {'Appendix ' if n.isalpha() else ''}{n}. {text}"


def subtitle(key: str, text: str, sub: int | None = None) -> str:
    """A subsection heading: ``### 6.1 Fig. 8 on SUMO …`` (``sub``), or the key's own dotted number (``ring``)."""
    return f"### {number(key, sub)} {text}"
