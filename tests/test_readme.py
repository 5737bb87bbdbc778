"""Every code block of the README and of ``docs/*.md`` runs as written, and the documents say what the package has.

A document's blocks run in order, in a fresh folder, by language:

* ``python``: in one namespace per document, so a later block may use an earlier one's names;
* ``sh``: every line that is not a comment is a command, run with this interpreter (``quicr-traffic``
  is ``python -m quicr_traffic.cli``, ``netconvert`` the ``eclipse-sumo`` wheel's);
* ``toml``: a scenario, loaded and validated; ``xml``: a file. A block whose paragraph starts with a
  file name in backticks (`` `my_nets/ring3.toml`: ``) is written to that file first, so the commands
  after it can read it.

A block that cannot run in a test says why on the line before it, ``<!-- not run: REASON -->``
(rendered as nothing); there are few. The README's Quickstart is the exception with a rule of its
own: its second command is what CI runs (``.ci/run``), and the first is the full study.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from analysis.verdicts import anchor

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
DOCUMENTS = [README, *DOCS]
QUICKSTART = "## Quickstart\n"
QUICKSTART_COMMANDS = ['pip install . && quicr-traffic run', 'pip install ".[test]" && pytest -q -n auto']
NOT_RUN = re.compile(r"<!-- not run: ([^>]+?) -->\n\Z")
#: Sections whose blocks a test of their own performs with stronger assertions (so they run once).
RUN_ELSEWHERE = {("sumo.md", "## Your own SUMO network\n"): "tests/sumo/test_recipe.py"}
#: A paragraph that starts with a file name in backticks names the block after it.
FILE_NAME = re.compile(r"`([\w./-]+\.(?:toml|xml))`")


@dataclass(frozen=True)
class Block:
    """One fenced code block of a document."""

    document: Path
    line: int
    language: str
    body: str
    section: str
    file: str | None
    not_run: str | None

    def where(self) -> str:
        return f"{self.document.relative_to(ROOT)}:{self.line}"


def blocks(document: Path) -> list[Block]:
    """The fenced blocks of ``document``, in order."""
    text = document.read_text(encoding="utf-8")
    found = []
    for match in re.finditer(r"^```([\w-]*)\n(.*?)^```[ \t]*$", text, flags=re.S | re.M):
        before = text[: match.start()]
        paragraph = before.rstrip("\n").rsplit("\n\n", 1)[-1]
        named = FILE_NAME.match(paragraph)
        marker = NOT_RUN.search(before)
        headings = re.findall(r"^#{1,6} .*$", before, flags=re.M)
        found.append(Block(document, before.count("\n") + 1, match.group(1), match.group(2),
                           headings[-1] + "\n" if headings else "", named.group(1) if named else None,
                           marker.group(1) if marker else None))
    return found


def command(line: str) -> list[str]:
    """A documented shell line as an argument list, with this interpreter and the repository's code."""
    head, *args = shlex.split(line)
    if head == "quicr-traffic":
        return [sys.executable, "-m", "quicr_traffic.cli", *args]
    if head == "python":
        return [sys.executable, *args]
    if head == "netconvert":
        from quicr_traffic.sumo._deps import sumo_binary

        return [sumo_binary("netconvert"), *args]
    return [head, *args]


def run_document(document: Path, folder: Path) -> tuple[str, list[str]]:
    """Run every block of ``document`` in ``folder``; returns what the Python blocks printed and what was skipped."""
    from quicr_traffic import load_scenario

    namespace: dict = {"__name__": "docs"}
    printed = io.StringIO()
    skipped: list[str] = []
    env = os.environ | {"PYTHONPATH": str(ROOT), "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
                        "MPLBACKEND": "Agg"}
    for block in blocks(document):
        if block.not_run or block.section == QUICKSTART or (document.name, block.section) in RUN_ELSEWHERE:
            continue
        if block.file:
            (folder / block.file).parent.mkdir(parents=True, exist_ok=True)
            (folder / block.file).write_text(block.body, encoding="utf-8")
        if block.language == "python":
            cwd = os.getcwd()
            os.chdir(folder)
            try:
                with contextlib.redirect_stdout(printed):
                    exec(compile(block.body, block.where(), "exec"), namespace)  # noqa: S102 - our own documents
            finally:
                os.chdir(cwd)
        elif block.language == "toml":
            path = folder / (block.file or f"block-{block.line}.toml")
            path.write_text(block.body, encoding="utf-8")
            load_scenario(str(path))
        elif block.language == "sh":
            for line in block.body.splitlines():
                if not line.strip() or line.lstrip().startswith("#"):
                    continue
                argv = command(line)
                if shutil.which(argv[0], path=env["PATH"]) is None:
                    skipped.append(f"{block.where()}: `{argv[0]}` is not installed")
                    continue
                done = subprocess.run(argv, cwd=folder, env=env, capture_output=True, text=True, timeout=600)
                assert done.returncode == 0, f"{block.where()}: {line}\n{done.stderr[-3000:]}"
        elif block.language != "xml" or not block.file:
            pytest.fail(f"{block.where()}: a ```{block.language} block must run, or say <!-- not run: why -->")
    return printed.getvalue(), skipped


@pytest.mark.parametrize("document", [d for d in DOCUMENTS if d.name != "python.md"],
                         ids=lambda d: str(d.relative_to(ROOT)))
def test_every_code_block_of_the_document_runs(document: Path, tmp_path: Path) -> None:
    printed, skipped = run_document(document, tmp_path)
    if document == README:
        final = float(re.search(r"QUICR after 200 episodes: ([0-9.]+)", printed).group(1))
        assert 0.7 < final <= 1.0
        assert (tmp_path / "results" / "first" / "analysis" / "equilibria.csv").is_file()
    if document.name == "cli.md":
        # Resumed, and rerun from its own config.toml: the same table, byte for byte.
        try_, again = tmp_path / "results" / "try", tmp_path / "results" / "again"
        assert (try_ / "episodes.parquet").read_bytes() == (again / "episodes.parquet").read_bytes()
        assert (try_ / "sweep.svg").is_file()
    if skipped:
        pytest.skip("every other block ran; " + "; ".join(skipped))


def test_the_using_it_from_python_examples_run(tmp_path: Path) -> None:
    pytest.importorskip("pettingzoo", reason="the env example needs the [envs] extra")
    document = ROOT / "docs" / "python.md"
    assert len([b for b in blocks(document) if b.language == "python"]) == 9
    printed, _ = run_document(document, tmp_path)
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
    freeway = float(re.search(r"SUMO freeway, random drivers: model G/G\* = ([0-9.]+)", printed).group(1))
    assert 0 < freeway <= 1
    grid = float(re.search(r"random agents: G/bound = ([0-9.]+)", printed).group(1))
    assert 0 < grid < 1
    # The quicr rewards of the allocation example, by hand: f_j(k) = w k exp(-k/c) with
    # k = (2, 3, 1) on c = (2, 4, 1), w = (1, 2, 5): road 2's driver is worth f_2(1) - f_2(0) = 5/e.
    quicr_line = next(line for line in printed.splitlines() if line.startswith("quicr "))
    assert quicr_line.split()[-1].rstrip("]") == f"{5 * 2.718281828459045 ** -1:.4f}"


def test_few_blocks_are_left_unrun_and_each_says_why() -> None:
    unrun = [b for d in DOCUMENTS for b in blocks(d) if b.not_run]
    assert len(unrun) <= 3, [b.where() for b in unrun]
    assert all(b.language == "text" for b in unrun), [b.where() for b in unrun if b.language != "text"]


def test_the_quickstart_is_two_commands_and_ci_runs_the_second() -> None:
    (block,) = [b for b in blocks(README) if b.section == QUICKSTART]
    assert block.body.splitlines() == QUICKSTART_COMMANDS
    assert QUICKSTART_COMMANDS[1] in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()


def test_the_readme_lists_every_built_in_scenario_and_its_model() -> None:
    from quicr_traffic import load_scenario
    from quicr_traffic.scenario import builtin_paths

    text = README.read_text(encoding="utf-8")
    table = text.split("The built-in scenarios", 1)[1].split("\n\n", 2)[1]
    rows = dict(re.findall(r"^\| `(\w+)` \| (\w+) \|", table, flags=re.M))
    assert sorted(rows) == sorted(p.stem for p in builtin_paths())
    for name, model in rows.items():
        assert load_scenario(name, calibration=False).model == model, name


def test_every_link_between_the_documents_resolves() -> None:
    for document in [*DOCUMENTS, ROOT / "networks" / "README.md"]:
        text = document.read_text(encoding="utf-8")
        assert not re.search(r"(/work/|/tmp/[a-z]|/home/[a-z]|/root/)", text), f"{document}: a machine's path"
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+:", target):
                continue
            path, _, fragment = target.partition("#")
            linked = (document.parent / path).resolve() if path else document
            assert linked.exists(), f"{document.relative_to(ROOT)}: {target}"
            if fragment and linked.suffix == ".md":
                headings = re.findall(r"^#{1,6} (.*)$", linked.read_text(encoding="utf-8"), flags=re.M)
                assert fragment in {anchor(h) for h in headings}, f"{document.relative_to(ROOT)}: {target}"


def test_a_link_that_names_a_report_section_names_the_one_it_links_to() -> None:
    """"[report §6.6](…REPORT.md#66-…)": the number a link's text gives is its heading's, so that a renumbering of
    the report cannot leave the guides pointing at one section while naming another."""
    link = re.compile(r"\[[^\]]*?(§|appendix )([0-9A-Z](?:\.?[0-9]+)*)[^\]]*\]\((?:\.\./)?analysis/REPORT\.md#([^)]+)\)")
    for document in DOCUMENTS:
        for kind, said, fragment in link.findall(document.read_text(encoding="utf-8")):
            numbered = re.match(r"^(a?)(\d+)-", fragment)
            lettered = re.match(r"^appendix-([a-z])-", fragment)
            if numbered:
                digits = numbered.group(2)
                heading = ("A." if numbered.group(1) else "") + ".".join(digits)
            elif lettered:
                heading = lettered.group(1).upper()
            else:
                continue
            assert said == heading, f"{document.relative_to(ROOT)}: {kind}{said} links to #{fragment}"


VERDICT_WORDS = ("consistent", "partly consistent", "not consistent", "no verdict")


def _report_section(report: str, fragment: str) -> str:
    """The text of the report's heading with GitHub anchor ``fragment``, down to the next heading at its level or above."""
    headings = [(m.start(), len(m.group(1)), anchor(m.group(2)))
                for m in re.finditer(r"^(#{1,6}) (.*)$", report, flags=re.M)]
    i = next(i for i, h in enumerate(headings) if h[2] == fragment)
    start, level = headings[i][:2]
    end = next((h[0] for h in headings[i + 1:] if h[1] <= level), len(report))
    return report[start:end]


def test_the_readme_headline_table_quotes_each_claims_verdict_and_effect_from_its_report_section() -> None:
    """The README's results table is claim -> verdict -> effect, and each row's words and numbers are the
    report section's own (the section its claim links to)."""
    report = (ROOT / "analysis" / "REPORT.md").read_text(encoding="utf-8")
    table = README.read_text(encoding="utf-8").split("## Results\n", 1)[1].split("\n## ", 1)[0]
    lines = [line for line in table.splitlines() if line.startswith("|")]
    assert lines[0] == "| claim (seed figure, scenario) | verdict | effect |"
    rows = [line.strip("|").split(" | ") for line in lines[2:]]
    assert 6 <= len(rows) <= 12  # a headline, not the report's verdict table again
    for claim, verdict, effect in rows:
        fragment = re.fullmatch(r" ?\[[^]]+\]\(analysis/REPORT\.md#([^)]+)\)", claim).group(1)
        section = _report_section(report, fragment)
        for number in re.findall(r"[+−-]?\d+\.\d+", effect):
            assert number in section, f"README's {number} is not in report #{fragment}"
        words = re.findall(r"\*\*([^*]+)\*\*", verdict)
        assert words or verdict.startswith("—"), claim
        for word in words:
            # A rule's verdict word is the section's, in bold; any other verdict is the section's own phrase.
            assert (f"**{word}**" if word in VERDICT_WORDS else word) in section, (word, fragment)


def test_the_readme_times_come_from_named_runs_in_docs_performance() -> None:
    """Every time or speed-up the README states is in the docs/performance.md entry of the run it names."""
    text = README.read_text(encoding="utf-8")
    performance = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    speed = text.split("**Speed**, from one named run", 1)[1].split("\n\n", 1)[0]
    date = re.search(r"(\d{4}-\d{2}-\d{2}) (\d{2}:\d{2}) UTC", speed)
    entry = performance.split(f"**Run of {date.group(1)} {date.group(2)}", 1)[1].split("\n* ", 1)[0]
    quoted = re.findall(r"(\d+(?:\.\d+)?)(?: s\b|×)", speed)
    assert len(quoted) >= 3
    measured = [float(m) for m in re.findall(r"(?<![\w.])\d+\.\d+|(?<![\w.])\d+(?![\d.])", entry)]
    for number in quoted:
        # Quoted at the README's precision: 4.9 s for the entry's 4.91, 22× for its 22.0×.
        digits = len(number.partition(".")[2])
        assert any(f"{m:.{digits}f}" == number for m in measured), number
    # Elsewhere the README states no times of its own: it links to the dated runs instead.
    rest = text.replace(speed, "")
    assert not re.findall(r"\d+(?:\.\d+)? (?:s|min|seconds|minutes)\b", rest)
    assert "docs/performance.md#the-quickstart" in text


def test_the_quickstart_quotes_what_its_first_command_prints(tmp_path: Path) -> None:
    """The Quickstart's numbers are those ``quicr-traffic run`` prints (the full traffic_50 study, ~10 s)."""
    quickstart = README.read_text(encoding="utf-8").split(QUICKSTART, 1)[1].split("\n## ", 1)[0]
    quoted = " ".join(quickstart.split("its rows read, for example,", 1)[1].split(".\n", 1)[0].split())
    done = subprocess.run([sys.executable, "-m", "quicr_traffic.cli", "run", "--no-plots", "--out", str(tmp_path / "r")],
                          capture_output=True, text=True, timeout=900, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr
    rows = {line.split()[1]: line for line in done.stdout.splitlines() if line.startswith("abstract ")}
    segments = re.findall(r"`(\w+)`: ([^;]+)", quoted)
    assert {name for name, _ in segments} == {"local", "quicr"}
    for name, segment in segments:
        # Every number of the segment but "90 %" (the level's name) is in the learner's printed row.
        numbers = re.findall(r"\d+(?:\.\d+)?(?:/\d+)?(?!\d| %)", segment)
        assert len(numbers) >= 3, segment
        printed = rows[name].replace("(", " ").replace(")", " ").split()
        assert all(n in printed for n in numbers), (name, numbers, rows[name])


def test_the_cli_synopsis_names_every_subcommand_and_every_flag() -> None:
    import argparse

    from quicr_traffic.cli import build_parser

    document = ROOT / "docs" / "cli.md"
    (synopsis,) = [b for b in blocks(document) if b.not_run and "quicr-traffic run" in b.body]
    (commands,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    numbers = ("one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")
    assert f"has {numbers[len(commands.choices) - 1]} subcommands" in document.read_text(encoding="utf-8")
    parts = re.split(r"^quicr-traffic (\w+)", synopsis.body, flags=re.M)[1:]
    shown = dict(zip(parts[::2], parts[1::2]))
    assert sorted(shown) == sorted(commands.choices)
    for name, parser in commands.choices.items():
        flags = [flag for action in parser._actions for flag in action.option_strings
                 if flag.startswith("--") and flag != "--help"]
        missing = [flag for flag in flags if not re.search(re.escape(flag) + r"(?![\w-])", shown[name])]
        assert not missing, f"docs/cli.md's synopsis of {name} leaves out {missing}"
