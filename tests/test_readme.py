"""The README's Python examples run as written, in order, and print what they promise."""

from __future__ import annotations

import contextlib
import io
import os
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(section: str) -> list[str]:
    text = README.read_text(encoding="utf-8")
    start = text.index(f"## {section}\n")
    end = text.find("\n## ", start + 1)
    return re.findall(r"```python\n(.*?)```", text[start:end if end >= 0 else None], flags=re.S)


def test_the_using_it_from_python_examples_run(tmp_path: Path) -> None:
    pytest.importorskip("pettingzoo", reason="the env example needs the [envs] extra")
    blocks = python_blocks("Using it from Python")
    assert len(blocks) == 7
    namespace: dict = {"__name__": "readme"}
    output = io.StringIO()
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        with contextlib.redirect_stdout(output):
            for block in blocks:
                exec(compile(block, str(README), "exec"), namespace)  # noqa: S102 - our own README
    finally:
        os.chdir(cwd)
    printed = output.getvalue()
    assert (tmp_path / "quicr.png").stat().st_size > 1000
    final = float(re.search(r"QUICR, last 30 episodes: ([0-9.]+)", printed).group(1))
    assert 0.8 < final <= 1.0
    assert printed.count("alpha=") == 6 and "price of anarchy" in printed
    # The study sweep: 2 algorithms x 2 epsilons x 2 alphas, one summary row each, and its figure.
    header = next(line for line in printed.splitlines() if line.split()[:3] == ["algorithm", "epsilon", "alpha"])
    rows = printed.splitlines()[printed.splitlines().index(header) + 1:][:8]
    assert len({tuple(row.split()[:3]) for row in rows}) == 8
    assert (tmp_path / "results" / "sweep" / "sweep.png").stat().st_size > 1000
    # G of k = (2, 3, 1) on c = (2, 4, 1), w = (1, 2, 5), by hand.
    e = 2.718281828459045
    assert f"G = {2 * e ** -1 + 2 * 3 * e ** -0.75 + 5 * e ** -1:.4f}" in printed
    assert "random drivers: G/G* = " in printed
    # The quicr rewards of the allocation example, by hand: f_j(k) = w k exp(-k/c) with
    # k = (2, 3, 1) on c = (2, 4, 1), w = (1, 2, 5): road 2's driver is worth f_2(1) - f_2(0) = 5/e.
    quicr_line = next(line for line in printed.splitlines() if line.startswith("quicr "))
    assert quicr_line.split()[-1].rstrip("]") == f"{5 * 2.718281828459045 ** -1:.4f}"
