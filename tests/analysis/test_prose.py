"""No fixed sentence in analysis/ states a finding the data could contradict (issue 22, M5).

Every interpretive sentence of the report is computed from the data (its wording chosen by a test
on the numbers: an ``if`` or a conditional expression), or it is marked as a conjecture (:data:`CONJECTURES`).
This test reads every string literal of ``analysis/`` that is not a docstring and not inside such a
branch, and fails on two kinds of fixed finding: a data-like fraction (``0.67``: a measured G/G*
written in by hand) and the words by which a sentence interprets (``barely``, ``grows with``,
``because`` ...). The literals that use those words for something other than a finding are listed
below, each with the reason it is not one; a new literal of either kind fails until it is computed,
marked, or listed here with its reason.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: The marks of a reading the data do not test: this report's wording, and the grid world's older one, which
#: analysis/gridworld.py keeps until it is renamed there (drop it then).
CONJECTURES = ("Conjecture (this report's, not tested here):",)
INTERPRETIVE = re.compile(
    r"\b(barely|rarely|rare|grows? with|declines? (?:after|before)|needs about|deteriorat\w+|overrates?|underrates?|"
    r"conservative|stagnates?|because|explains?|cannot be the|therefore|proves?|shows? that|wins?|beats?)\b", re.I)
#: A fraction with two or more decimals, written in by hand (0.05, 0.02 and 0.04 are the rules' thresholds).
FRACTION = re.compile(r"(?<![\w.{])0\.\d{2,}")
THRESHOLDS = {"0.05", "0.02", "0.04", "0.01"}

#: (module, a piece of the literal): why it is not a finding.
NOT_FINDINGS = {
    ("gridworld.py", "DL stagnates below QUICR (rule:"): "the seed's claim, with its rule",
    ("gridworld.py", "Q deteriorates as agents are added"): "the seed's claim, quoted",
    ("gridworld.py", "the seed's sentence has two parts"): "rule 7's definition, quoting the seed's two sentences",
    ("gridworld.py", "**Rule 12 here** (Figs. 4 and 7: \"Q deteriorates\""): "rule 12's reading here, quoting the "
        "seed's two scaling claims it decides",
    ("tragedy.py", "because the counterfactual term does not depend"): "a property of the reward, proved in the text",
    ("rules_study.py", "QUICR beats all three others (same rule as above) under"):
        "a computed list: the rules under which the rule just defined holds",
    ("curves.py", "The grid world's own rules (\"performs poorly\", \"barely above random\""):
        "the names of rules defined in section 8, quoted",
    ("sumo.py", "are therefore a **lane-change execution check**"):
        "the section's framing, following from the numbers printed before it",
}


def _literals(path: Path) -> list[tuple[int, str]]:
    """The non-docstring string literals of a module outside any if/else branch: (line, text), f-strings with {}."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip: set[int] = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)) and body \
                and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
            skip.add(id(body[0].value))
        if isinstance(node, ast.JoinedStr):
            skip.update(id(v) for v in node.values)
        branches = ([node.body, node.orelse] if isinstance(node, ast.IfExp) else
                    [*node.body, *node.orelse] if isinstance(node, ast.If) else [])
        for branch in branches:
            skip.update(id(inner) for inner in ast.walk(branch))
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            text = node.value
        elif isinstance(node, ast.JoinedStr):
            text = "".join(v.value if isinstance(v, ast.Constant) else "{}" for v in node.values)
        else:
            continue
        if len(text) >= 20 and " " in text:  # prose, not a key, a column name or a colour
            out.append((node.lineno, text))
    return out


def fixed_findings(root: Path) -> list[str]:
    """Every fixed literal of ``root/analysis`` that reads as a finding and is neither marked nor listed."""
    found = []
    for path in sorted((root / "analysis").rglob("*.py")):
        for line, text in _literals(path):
            marked = any(mark in text for mark in CONJECTURES)
            if marked or any(path.name == module and piece in text for module, piece in NOT_FINDINGS):
                continue
            words = [m.group(0) for m in INTERPRETIVE.finditer(text)]
            fractions = [f for f in FRACTION.findall(text) if f not in THRESHOLDS]
            if words or fractions:
                found.append(f"{path.relative_to(root)}:{line}: {words + fractions}: {text[:100]!r}")
    return found


def test_no_fixed_sentence_in_analysis_states_a_finding() -> None:
    assert fixed_findings(ROOT) == []


def test_the_scan_catches_a_fixed_finding_and_spares_a_computed_one(tmp_path: Path) -> None:
    module = tmp_path / "analysis" / "made_up.py"
    module.parent.mkdir()
    module.write_text(
        'def write(x):\n'
        '    """A docstring may say refusals barely matter."""\n'
        '    a = "Refusals barely depend on density in these runs."\n'
        '    b = f"the random level (0.67–0.72 here) and {x:.3f}"\n'
        '    c = "they barely depend on density" if x < 0.3 else "they depend on density"\n'
        '    d = "Conjecture (this report\'s, not tested here): the marginals are jumpy, which explains the gap."\n'
        '    return a, b, c, d\n', encoding="utf-8")
    found = fixed_findings(tmp_path)
    assert len(found) == 2
    assert "made_up.py:3: ['barely']" in found[0] and "made_up.py:4: ['0.67', '0.72']" in found[1]
    # The listed reasons are all still needed: each names a literal that exists.
    for module_name, piece in NOT_FINDINGS:
        assert any(piece in text for path in (ROOT / "analysis").rglob(module_name) for _, text in _literals(path)), piece
