"""The report's shared writing helpers: markdown being assembled, tables, budget text and the verdict rule.

Every section module (``analysis/sections/``) and the studies with sections of their own
(``analysis/ring_study.py`` ...) write through these; nothing here imports a section or the
builder, ``analysis/make_report.py``.
"""

from __future__ import annotations

import argparse
import math
import subprocess
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from analysis import curves
from quicr_traffic import plots
from quicr_traffic.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
#: The quick report draws its figures at half the report's resolution: rasterising and PNG-encoding
#: them at 200 dpi took about a sixth of its time. (The robustness section keeps its 200 dpi, which
#: tests/analysis/test_robustness.py asserts for legibility.)
QUICK_DPI = 72


@dataclass
class Report:
    """Markdown being assembled, and where its figures go."""

    out: Path
    quick: bool
    svg: bool = False
    lines: list[str] = field(default_factory=list)

    @property
    def figures(self) -> Path:
        path = self.out / "figures"
        path.mkdir(parents=True, exist_ok=True)
        return path

    def add(self, *lines: str) -> None:
        self.lines.extend(lines)

    def figure(self, fig, name: str, caption: str) -> None:
        plots.save(fig, self.figures / name, svg=self.svg, dpi=QUICK_DPI if self.quick else plots.SAVE_DPI)
        self.add(f"![{caption}](figures/{name})", "", f"*{caption}*", "")

    def table(self, frame: pd.DataFrame, floatfmt: str = ".3f") -> None:
        self.add(markdown_table(frame, floatfmt), "")

    def text(self) -> str:
        return "\n".join(self.lines).rstrip("\n") + "\n"


@dataclass
class Context:
    """The study data a section reads: the command's options, the output folder, the studies and their tables.

    ``data`` maps a study key to its ``(episodes, summary)`` tables; ``sections`` is the report's list
    of sections (the appendix lists them).
    """

    args: argparse.Namespace
    out: Path
    specs: dict[str, Scenario]
    data: dict = field(default_factory=dict)
    sections: tuple = ()

    def report(self) -> Report:
        """A fresh, empty section to write into."""
        return Report(out=self.out, quick=self.args.quick, svg=self.args.svg)


def p_floor(seeds: int) -> str:
    """The p floor (Definitions) of a test on ``seeds`` paired seeds, in the report's one wording."""
    from quicr_traffic.stats import EXACT_LIMIT

    if seeds <= EXACT_LIMIT:
        return f"p floor {2 / 2 ** seeds:.2g} (exact test, 2/2ⁿ at n = {seeds})"
    return f"p floor 1e-05 (random sign vectors, n = {seeds})"


def markdown_table(frame: pd.DataFrame, floatfmt: str = ".3f") -> str:
    """A DataFrame as a GitHub-flavoured Markdown table."""
    # A column whose finite values are all whole (counts, episodes) prints as integers; any other
    # float column keeps ``floatfmt`` for every value, so 1.0 next to 0.937 reads "1.000".
    whole = {
        column: all(isinstance(v, float) and (not math.isfinite(v) or v.is_integer()) for v in frame[column])
        for column in frame.columns
    }

    def cell(value, column) -> str:
        if isinstance(value, float):
            if math.isinf(value):
                return "never"
            if math.isnan(value):
                return "—"
            return format(value, ".0f") if whole[column] else format(value, floatfmt)
        return str(value)

    header = "| " + " | ".join(str(c) for c in frame.columns) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = ["| " + " | ".join(cell(v, c) for v, c in zip(row, frame.columns)) + " |"
            for row in frame.itertuples(index=False)]
    return "\n".join([header, rule, *body])


def budget_text(s: Scenario) -> str:
    return f"{s.learning.seeds} seeds × {s.learning.episodes} episodes"


def window_text(s: Scenario) -> str:
    return f"trailing mean over {plots.default_window(s.learning.episodes)} episodes"


def bracket(ci: tuple[float, float], digits: int = 3) -> str:
    """`` [lo, hi]`` of a 95 % interval, or nothing where there is none (one seed gives NaN bounds)."""
    lo, hi = ci
    return f" [{lo:.{digits}f}, {hi:.{digits}f}]" if math.isfinite(lo) and math.isfinite(hi) else ""


#: The verdict of a claim in a study that checks execution, not the claim (the SUMO highway: free flow, with the
#: abstract formula as its reward), whatever its budget.
NOT_JUDGED = "**not judged** (lane-change execution check)"


def verdict_words(ok: bool, *, execution_check: bool = False) -> Callable[..., str]:
    """Rule 1 for a claim table: the verdict word of each claim, or "no verdict" for all when ``ok`` is false.

    ``ok`` is :func:`analysis.curves.enough` of the study's budget; the returned function takes
    ``(holds, partly=False)`` like :func:`analysis.curves.word`. With ``execution_check`` every claim
    is :data:`NOT_JUDGED`: the study is no independent evidence on the seed's claims.
    """
    if execution_check:
        return lambda holds, partly=False: NOT_JUDGED
    if ok:
        return curves.word
    return lambda holds, partly=False: curves.NO_VERDICT


def run_benchmark(command: list[str]) -> str:
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=False)
    lines = [line for line in done.stdout.splitlines() if "pyarrow" not in line and "Try to uninstall" not in line]
    if done.returncode != 0:
        lines.append(f"(benchmark failed with exit code {done.returncode}: {done.stderr.strip().splitlines()[-1:]})")
    return "\n".join(lines)
