"""The report's verdicts: every claim table of the assembled report, gathered into the answer up front (the seed's
sentences by setting and verdict, where the answer turns, the sentences counted) and into one table of every row in
an appendix, with the multiplicity correction.

A *claim table* is any Markdown table of the report with a column naming a claim (its header
contains "claim") and a column whose header starts with "verdict". Each of its rows becomes one row here: the
claim, its verdict, the evidence printed beside it (the "measured here" or "effect" column)
and a link to the section it stands in. The table is rebuilt from the report's text each time
the report is assembled, so it always says what the sections below it say, whichever of them
was rebuilt last (``python -m analysis --only KEY``).

A verdict *rests on* a p whichever way it points. One that asserts (consistent, partly consistent,
holds) rests on the largest p below the rules' 0.05 printed in its evidence: the weakest of the
tests it needs. One that denies (not consistent) rests on a p only where its rule needs a test
significantly against the sentence to give that word rather than no verdict (:data:`AGAINST`), and
then on the smallest such p (any one of them gives the word). A verdict is *borderline* when that
p is at least 0.01, and every verdict that rests on a p is checked against Holm's step-down
correction (:func:`holm`). A row of a claim table whose verdict cell
starts with :data:`REPEATED` repeats a claim of another table and is not gathered twice.
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass

from analysis import curves
from quicr_traffic.stats import EXACT_LIMIT

#: A p of 1e-05 is the floor of the 100,000 random sign flips, not a measured probability.
RESAMPLING_FLOOR = 1e-5
#: Below ALPHA but above this, a verdict resting on the p is marked borderline.
BORDERLINE = 0.01

#: A claim-table row whose verdict cell starts with this repeats a row of another claim table (the
#: single-step DL variants list the built-in DL beside the fixed roads): it is not gathered twice.
REPEATED = "as in the claim table above"
#: Between a seed sentence and the variant a row tests ("DL performs nearly identically to QUICR — with DL's
#: counterfactual at the fixed road 0"): rows of one sentence are tallied together per sentence.
VARIANT = "—"
#: A claim that begins so is this project's hypothesis, not a sentence of the seed: tallied apart.
PROJECT_READING = "(this project's reading"
#: Verdicts that assert that the seed's sentence holds, in part or in full: they rest on their tests' p.
ASSERTING = ("consistent", "partly consistent", "holds")

#: Words with which a part of a row's evidence says that its comparison failed: its p supports no verdict.
FAILED = ("(not learned", "(cannot decide)", "straddles", "not shown")
#: Words with which a part of a row's evidence says that its test went significantly against the sentence, where
#: the rule needs that to deny rather than withhold: a learner's learned test significantly below its random level
#: (rule 2), rule 3's significant difference beyond ±0.04, and section 2's difference significantly below 0 (its
#: *better* test contradicted). A row whose evidence opens with
#: :data:`analysis.curves.CONTRADICTED` (rule 2's comparison significantly against, a favoured learner's test
#: undecided) rests on the comparison printed right after the mark, the first p of its evidence.
AGAINST = (curves.NOT_LEARNED, "a significant difference beyond", "by rule 2: contradicted")
#: The verdict that denies; with :data:`AGAINST` it may rest on a p.
DENYING = "not consistent"

_P_VALUE = re.compile(r"\bp = ([0-9.]+(?:e-?\d+)?)")


@dataclass(frozen=True)
class Claim:
    """One row of a claim table: where it stands (heading and its anchor), the claim, its verdict, the evidence."""

    heading: str
    anchor: str
    claim: str
    verdict: str
    evidence: str
    #: The seed sentence the row tests: the claim cell up to :data:`VARIANT`, without the row's context columns.
    sentence: str = ""
    #: The number of the nearest numbered heading above the row ("6.5"), to name the section in short.
    number: str = ""

    @property
    def p_values(self) -> list[float]:
        return [float(p) for p in _P_VALUE.findall(self.evidence)]

    @property
    def word(self) -> str:
        """The verdict without its bold marks: ``consistent``, ``not judged (lane-change execution check)``."""
        return re.sub(r"\*", "", self.verdict).strip().lower()

    @property
    def supporting_p_values(self) -> list[float]:
        """The printed p of the tests that support the verdict: those of every ";"-separated part of the evidence
        that does not say its comparison failed (:data:`FAILED`, e.g. "not shown above 0 by rule 2")."""
        return [float(p) for part in self.evidence.split(";") if not any(f in part for f in FAILED)
                for p in _P_VALUE.findall(part)]

    @property
    def against_p_values(self) -> list[float]:
        """The printed p of the tests significantly against the sentence that a not consistent verdict needs
        (:data:`AGAINST`; after a :data:`analysis.curves.CONTRADICTED` mark, the first p of the evidence)."""
        if self.evidence.startswith(curves.CONTRADICTED):
            return self.p_values[:1]
        return [float(p) for part in self.evidence.split(";") if any(a in part for a in AGAINST)
                for p in _P_VALUE.findall(part)]

    @property
    def rests_on(self) -> float | None:
        """The p a verdict rests on: for one that asserts, the largest p below ALPHA among the tests that support
        it (:attr:`supporting_p_values`; the weakest test it needs); for a not consistent verdict, the smallest p
        below ALPHA among the tests against the sentence it needs (:attr:`against_p_values`; any one gives the
        word); None for a verdict that prints no such p (e.g. not consistent because a test failed)."""
        if self.word in ASSERTING:
            below = [p for p in self.supporting_p_values if p < curves.ALPHA]
            return max(below) if below else None
        if self.word == DENYING:
            below = [p for p in self.against_p_values if p < curves.ALPHA]
            return min(below) if below else None
        return None

    @property
    def borderline(self) -> bool:
        """A verdict resting on a p in [0.01, 0.05)."""
        return self.rests_on is not None and self.rests_on >= BORDERLINE


#: The grid world's settings by the state, discount or token pay a row's claim names.
GRID_SETTINGS = (
    "grid world, the seed's state (the square alone)",
    "grid world, the seed's state with a discount (γ < 1, the seed's footnote 2)",
    "grid world, eq. 11 read literally (a token pays once per agent on it; state step and square)",
    "grid world, this package's state (step and square)",
)
#: What an abstract-model row's claim says when it reads the road set unweighted, the seed's eq. 13 as printed
#: (section 4): a setting of its own, as the grid world's eq. 11 read literally is.
UNWEIGHTED_ROADS = "roads: unweighted (eq. 13 as printed)"
#: What a grid-world row's claim says when its QUICR is removed for the whole episode (section 2's ``quicr_episode``),
#: and what its setting adds to the grid setting it names: the seed's definition of the counterfactual (Sec. 3.3),
#: which gives the grid world's verdicts. The rows that do not read QUICR (Q against local Q, rules 8 and 12 on Q and
#: local Q) read the same runs whichever counterfactual QUICR has, and count in this setting too.
WHOLE_EPISODE = "the agent removed for the whole episode"
WHOLE_EPISODE_SETTING = ", QUICR as the seed defines it (Sec. 3.3: the agent removed for the whole episode)"
#: What a grid-world row's claim says when its QUICR is this package's variant (section 2's ``COUNTERFACTUAL``).
CURRENT_STEP = "the agent removed at the current step only"
#: What the setting of those rows adds: this package's variant (the agent removed at the current step only), read
#: beside the seed's definition as a sensitivity reading. Its rows count in their own setting, never in a verdict
#: pooled over settings (:func:`verdict_rows`).
VARIANT_SETTING = ", QUICR as this package's current-step variant (a sensitivity reading)"
#: The traffic settings, each the rows of its sections (:func:`setting`).
ABSTRACT_SETTING = "abstract road model (the seed's traffic domain; this project's road set)"
UNWEIGHTED_SETTING = "abstract road model, eq. 13 as printed (this project's road set with every weight 1)"
HIGHWAY_SETTING = "SUMO highway (a lane-change execution check)"
RING_SETTING = "SUMO ring (this project's test bed, taught by the model, judged by SUMO's measured score)"
FREEWAY_SETTING = "SUMO freeway (this project's test bed, where SUMO also teaches)"
#: The settings a row can test, in the order the tally prints them: the seed's own setups first, then this
#: project's additions, each grid setting followed by its rows with the whole-episode counterfactual. :func:`setting`
#: places a row by its section number and the state, pay or counterfactual it names.
SETTINGS = (
    *(label for grid in GRID_SETTINGS for label in (grid + WHOLE_EPISODE_SETTING, grid + VARIANT_SETTING)),
    ABSTRACT_SETTING, UNWEIGHTED_SETTING, HIGHWAY_SETTING, RING_SETTING, FREEWAY_SETTING,
)


def setting(c: Claim) -> str:
    """Which of :data:`SETTINGS` a row tests: the grid world (section 2) by the state, discount or token pay its claim
    names (:data:`GRID_SETTINGS`), and by QUICR's counterfactual: the variant's setting where the claim reads QUICR
    removed at the current step only (:data:`CURRENT_STEP`), the seed's definition's otherwise (a row that does not
    read QUICR is the same under both); SUMO by its subsection (6.1–6.4 the highway, 6.5 the ring, 6.6 the freeway),
    every other section the abstract model, on this project's road set or unweighted (:data:`UNWEIGHTED_ROADS`)."""
    if c.number.split(".")[0] == "2":
        if "state: the square alone" in c.claim:
            grid = GRID_SETTINGS[1] if "discount γ = " in c.claim else GRID_SETTINGS[0]
        elif "token pay: eq. 11" in c.claim:
            grid = GRID_SETTINGS[2]
        else:
            grid = GRID_SETTINGS[3]
        return grid + (VARIANT_SETTING if CURRENT_STEP in c.claim and WHOLE_EPISODE not in c.claim
                       else WHOLE_EPISODE_SETTING)
    if c.number.split(".")[0] == "6":
        return {"6.5": RING_SETTING, "6.6": FREEWAY_SETTING}.get(c.number, HIGHWAY_SETTING)
    return UNWEIGHTED_SETTING if UNWEIGHTED_ROADS in c.claim else ABSTRACT_SETTING


#: The kinds of row :func:`set_apart` counts apart from the substantive ones, in the order the header names them.
APART = ("degenerate", "by construction", "signature", "own reading", "sensitivity")
#: The evidence of a signature row says so (section 2's token-value-underfoot rows).
SIGNATURE = "a signature of the seed's cause, not a test of it"
#: The mark in the evidence of a row reading a definition otherwise than the row that gives the sentence its
#: verdict (the single-step DL's fixed counterfactual roads): how much the verdict depends on that reading.
SENSITIVITY = "a sensitivity reading, not the sentence's verdict:"
_QUICR_LOCAL = re.compile(r"\bquicr − local\b", re.IGNORECASE)


def by_construction(c: Claim) -> bool:
    """A row of the eq.-11-literal setting (:data:`GRID_SETTINGS` [2]) whose test sets QUICR against local Q: under
    that pay the runs of QUICR's current-step variant are local Q's bit for bit (section 2.2), so the comparison is decided by
    construction. The row prints a QUICR − local difference, or compares QUICR with "the best of the others" (local Q
    among them). The same rows with QUICR removed for the whole episode are not: that reward is not local Q's."""
    return setting(c) == GRID_SETTINGS[2] + VARIANT_SETTING and (bool(_QUICR_LOCAL.search(c.evidence)) or "best of the others" in c.claim)


def set_apart(c: Claim) -> str | None:
    """Which of :data:`APART` a row is, the first that applies, or None for a substantive row: *degenerate* (its
    evidence opens with :data:`analysis.curves.DEGENERATE`: no learner it compares learned, or a favoured learner's
    learned test cannot decide), *by construction* (:func:`by_construction`), *signature* (:data:`SIGNATURE`: a
    signature of the seed's cause, not a test), *own reading* (:data:`PROJECT_READING`: this project's hypothesis),
    *sensitivity* (:data:`SENSITIVITY`: another reading of a definition, beside the row that gives the verdict).

    A row marked :data:`analysis.curves.CONTRADICTED` (a favoured learner's learned test cannot decide, but the
    comparison is significantly against the sentence) is substantive, as the Scope's rule 2 says: it stays not
    consistent, and counts, its p corrected by Holm's like any other."""
    if c.evidence.startswith(curves.DEGENERATE):
        return APART[0]
    if by_construction(c):
        return APART[1]
    if SIGNATURE in c.evidence:
        return APART[2]
    if c.sentence.startswith(PROJECT_READING):
        return APART[3]
    if SENSITIVITY in c.evidence:
        return APART[4]
    return None


def setting_table(found: list[Claim], *, apart: bool = True) -> list[str]:
    """Markdown lines: the rows' verdict words counted per :func:`setting`, so that what holds under the seed's own
    setups is read apart from what holds under this project's additions; with ``apart``, a last column counts the
    rows :func:`set_apart` sets apart, by kind."""
    words = [w for w in curves.VERDICT_WORDS if any(c.word == w for c in found)]
    lines = ["| setting | rows | " + " | ".join(words) + " | other words |" + (" set apart |" if apart else ""),
             "|---|---|" + "---|" * len(words) + "---|" + ("---|" if apart else "")]
    for label in SETTINGS:
        rows = [c for c in found if setting(c) == label]
        if not rows:
            continue
        counts = [sum(1 for c in rows if c.word == w) for w in words]
        kinds = [(k, sum(1 for c in rows if set_apart(c) == k)) for k in APART]
        said = ", ".join(f"{n} {k}" for k, n in kinds if n) or "none"
        lines.append(f"| {label} | {len(rows)} | " + " | ".join(str(n) for n in counts)
                     + f" | {len(rows) - sum(counts)} |" + (f" {said} |" if apart else ""))
    return lines


def apart_tally(found: list[Claim]) -> str:
    """One paragraph: the rows set apart (:func:`set_apart`), each kind with its verdict words, and the substantive
    rest with theirs. The verdict words are the sections'; only the counting differs."""
    def words_of(rows: list[Claim]) -> str:
        counts: dict[str, int] = {}
        for c in rows:
            counts[c.word] = counts.get(c.word, 0) + 1
        order = [w for w in curves.VERDICT_WORDS if w in counts] + sorted(w for w in counts if w not in curves.VERDICT_WORDS)
        return ", ".join(f"{counts[w]} {w}" for w in order)

    meaning = {
        "degenerate": "no learner the row compares has learned, or a learner it favours has a learned test that "
                      "cannot decide and the comparison does not contradict the sentence (rule 2); the evidence opens "
                      "with the mark. A row whose comparison is significantly against the sentence there is marked "
                      "*against the sentence* and counted, as rule 2 says",
        "by construction": "eq. 11 read literally, where QUICR's runs are local Q's bit for bit, and the row sets "
                           "QUICR against local Q",
        "signature": "a signature of the seed's cause, not a test of it",
        "own reading": "this project's own readings, not the seed's sentences",
        "sensitivity": "another reading of a definition, beside the row that gives the sentence its verdict",
    }
    parts = []
    for kind in APART:
        rows = [c for c in found if set_apart(c) == kind]
        if rows:
            parts.append(f"{len(rows)} {kind} ({meaning[kind]}: {words_of(rows)})")
    rest = [c for c in found if set_apart(c) is None]
    return (f"**Counted apart.** Of the {len(found)} rows, " + "; ".join(parts)
            + f". The other {len(rest)} rows are the substantive ones: {words_of(rest)}.")


#: The word :func:`sentence_words` gives a sentence whose rows disagree.
MIXED = "mixed"
#: Words with which a no verdict row's evidence says that rule 1 withheld it (the study too small, or a learner it
#: reads still rising) rather than that a test could not decide.
WITHHELD = ("no verdict by rule 1", "so withheld", "unconverged", "rule 1 (budget): not settled")


def verdict_rows(found: list[Claim]) -> list[Claim]:
    """The rows a verdict pooled over settings reads: every row but those of QUICR's current-step variant in the grid
    world (:data:`VARIANT_SETTING`), a sensitivity reading beside the seed's definition, counted in its own setting."""
    return [c for c in found if not setting(c).endswith(VARIANT_SETTING)]


def withheld(c: Claim) -> bool:
    """A no verdict row that rule 1 withheld (:data:`WITHHELD`): it was not judged, so its sentence's verdict is
    that of the rows that were."""
    return c.word == "no verdict" and any(w in c.evidence for w in WITHHELD)


def was_judged(c: Claim, word_of=lambda c: c.word) -> bool:
    """Whether a row was judged: not withheld by rule 1 (:func:`withheld`), not not testable here, and not made no
    verdict by the reading ``word_of`` (Holm's, :func:`corrected`)."""
    said = word_of(c)
    return not withheld(c) and said == c.word and said != curves.NOT_TESTABLE


def setting_words(found: list[Claim], word_of=lambda c: c.word) -> dict[tuple[str, str, str], dict[str, tuple[str, bool]]]:
    """Per seed sentence (keyed as :func:`sentence_words`), per :func:`setting`: (the setting's word, whether any of
    its rows there was judged). Within a setting, rows rule 1 withholds (:func:`withheld`) and rows *not testable
    here* (or made no verdict by the reading ``word_of``, as Holm's correction) are not judged, and leave the word to
    the rows that were; a no verdict of another rule (a test that cannot decide) beside a decided row makes it
    :data:`MIXED`. A setting none of whose rows was judged gives their common word (no verdict, not testable here).
    The rows :func:`set_apart` sets apart test no sentence of the seed and are left out."""
    groups: dict[tuple[str, str, str], dict[str, set[tuple[str, bool]]]] = {}
    for c in found:
        if set_apart(c) is None:
            groups.setdefault((c.number, c.heading, c.sentence), {}).setdefault(setting(c), set()).add(
                (word_of(c), was_judged(c, word_of)))
    out: dict[tuple[str, str, str], dict[str, tuple[str, bool]]] = {}
    for key, by_setting in groups.items():
        for label, said in by_setting.items():
            # A row rule 1 withholds (too few seeds or episodes, a learner still rising) has not been judged, so it
            # leaves the verdict to the rows of its setting that were; a no verdict of another rule (a CI
            # straddling its line) was judged, and makes the sentence mixed where another row decides it.
            judged = {w for w, ok in said if ok or w not in ("no verdict", curves.NOT_TESTABLE)}
            words = judged or {w for w, _ in said}
            out.setdefault(key, {})[label] = (next(iter(words)) if len(words) == 1 else MIXED, bool(judged))
    return out


def sentence_words(found: list[Claim], word_of=lambda c: c.word) -> dict[tuple[str, str, str], str]:
    """Each seed sentence's verdict (keyed ``(number, heading, sentence)``): the rows of one sentence in one section
    (its variants, cases and teachers, in one setting or several) count once, with their common word (``word_of`` a
    row), or :data:`MIXED`. Rows that were not judged (rule 1 withheld them, their setting cannot test them, or the
    reading ``word_of`` withholds them, as Holm's correction) leave the verdict to the rows that were, in their
    setting and across settings (:func:`setting_words`; :func:`withheld_settings` names the settings that judged
    nothing beside ones that did). A no verdict of another rule (a test that cannot decide) beside a decided row
    makes the sentence mixed; the rows :func:`set_apart` sets apart are left out."""
    out = {}
    for key, by_setting in setting_words(found, word_of).items():
        judged = {word for word, ok in by_setting.values() if ok}
        words = judged or {word for word, _ in by_setting.values()}
        out[key] = next(iter(words)) if len(words) == 1 else MIXED
    return out


def withheld_settings(found: list[Claim], word_of=lambda c: c.word) -> dict[tuple[str, str, str], list[str]]:
    """Per seed sentence judged in some setting, the settings where none of its rows was judged other than for
    being not testable there (rule 1 withheld them, or the reading ``word_of``): the word pooled over settings
    (:func:`sentence_words`) is the judged settings', and these are named beside it."""
    out = {}
    for key, by_setting in setting_words(found, word_of).items():
        if any(ok for _, ok in by_setting.values()):
            held = [label for label, (word, ok) in by_setting.items() if not ok and word != curves.NOT_TESTABLE]
            if held:
                out[key] = held
    return out


def corrected(lost: frozenset[int] | set[int]):
    """The reading of a row's word that Holm's correction gives: **no verdict** where the row's verdict rests on a p
    the correction does not keep (``lost``: the rows' ids), its own word otherwise. :func:`sentence_words` counts a
    row so read as not judged, as it does a row rule 1 withholds."""
    return lambda c: curves.NO_VERDICT.strip("*") if id(c) in lost else c.word


def sentence_tally(found: list[Claim], *, named: bool = True, word_of=lambda c: c.word) -> str:
    """The tally per seed sentence (:func:`sentence_words`, rows read by ``word_of``), the mixed ones named
    (``named``); the rows set apart are not counted."""
    apart = sum(1 for c in found if set_apart(c) is not None)
    groups = sentence_words(found, word_of)
    words: dict[str, int] = {}
    mixed = []
    for (number, _, sentence), word in groups.items():
        if word != MIXED:
            words[word] = words.get(word, 0) + 1
        else:
            mixed.append(f"{sentence} (section {number})")
    order = [w for w in curves.VERDICT_WORDS if w in words] + sorted(w for w in words if w not in curves.VERDICT_WORDS)
    text = (f"Counted per seed sentence (the rows of one sentence in one section, its variants and cases, count once, "
            "with the verdict of the rows rule 1 lets judge and their setting can test; a no verdict of another rule, "
            "a test that cannot decide, beside a row that decides makes the sentence mixed; where a section judges "
            "the sentence in several settings and rule 1 or Holm's correction withholds every row of one, the word "
            "is the other settings' and the withheld setting is named beside it): "
            f"{len(groups)} sentences, " + ", ".join(f"{words[w]} {w}" for w in order))
    if mixed:
        text += f", {len(mixed)} mixed" + (" (the verdict depends on the variant: " + "; ".join(mixed) + ")"
                                           if named else "")
    text += "."
    if apart:
        text += f" The {apart} rows set apart (below) are not counted."
    return text


def short_sentence(sentence: str) -> str:
    """A seed sentence without the rule the row names (``"QUICR ends highest (rule: 11)"`` → ``"QUICR ends highest"``)."""
    return re.sub(r"\s*\(rule:[^()]*(?:\([^()]*\)[^()]*)*\)", "", sentence).strip()


def sentences_by_setting(found: list[Claim], lost: frozenset[int] = frozenset()) -> dict[str, dict[str, list[str]]]:
    """Per :data:`SETTINGS` label, the seed sentences of its substantive rows grouped by their verdict
    (:func:`sentence_words`, within the setting, with Holm's correction read in: :func:`corrected`), each named once
    with the sections that judge it; a name ends in ‡ where the correction changed its verdict (``lost``: the ids of
    the rows whose p it does not keep)."""
    out: dict[str, dict[str, list[str]]] = {}
    for label in SETTINGS:
        rows = [c for c in found if setting(c) == label]
        where: dict[tuple[str, str], list[str]] = {}
        marked: dict[tuple[str, str], bool] = {}
        uncorrected = sentence_words(rows)
        for (number, heading, sentence), word in sentence_words(rows, corrected(lost)).items():
            key = (word, short_sentence(sentence))
            where.setdefault(key, []).append(number)
            marked[key] = marked.get(key, False) or uncorrected[number, heading, sentence] != word
        # A sentence whose every row in this setting is set apart is named too, under the kind that sets it apart,
        # so that the glance does not drop it silently (the freeway's comparisons where QUICR's learning is unshown).
        judged = {(c.number, short_sentence(c.sentence)) for c in rows if set_apart(c) is None}
        for c in rows:
            kind = set_apart(c)
            if kind is not None and (c.number, short_sentence(c.sentence)) not in judged:
                numbers = where.setdefault((f"set apart ({kind})", short_sentence(c.sentence)), [])
                if c.number not in numbers:
                    numbers.append(c.number)
                marked[f"set apart ({kind})", short_sentence(c.sentence)] = False
        if where:
            out[label] = {}
            for (word, sentence), numbers in where.items():
                numbered = ", ".join(n for n in numbers if n)
                name = (f"{sentence} ({numbered})" if numbered else sentence) + (" ‡" if marked[word, sentence] else "")
                out[label].setdefault(word, []).append(name)
    return out


def sentence_setting_table(found: list[Claim], word_of=lambda c: c.word) -> list[str]:
    """Markdown lines: the seed sentences counted per setting in the tally's unit (:func:`sentence_words`: a
    sentence in one section counts once; rows read by ``word_of``), from the substantive rows, so that the settings
    do not mix."""
    counted = {label: list(sentence_words([c for c in found if setting(c) == label], word_of).values())
               for label in SETTINGS}
    said = [w for ws in counted.values() for w in ws]
    words = [w for w in (*curves.VERDICT_WORDS, MIXED) if w in said]
    others = sorted(set(said) - set(words))
    lines = ["| setting | sentences | " + " | ".join([*words, *others]) + " |",
             "|---|---|" + "---|" * (len(words) + len(others))]
    for label, ws in counted.items():
        if ws:
            counts = [ws.count(w) for w in (*words, *others)]
            lines.append(f"| {label} | {len(ws)} | " + " | ".join(str(n) for n in counts) + " |")
    return lines


#: The seed sentence on QUICR's standing that the summary names in each setting: its headline.
HEADLINE = re.compile(r"^QUICR (ends highest|ends above)")


def where_quicr_ends(said: dict[tuple[str, str, str], str]) -> str:
    """The words of the headline sentences (:data:`HEADLINE`) among ``said`` (:func:`sentence_words`), each with the
    sections that give it: ``"QUICR ends highest: consistent (2.2, 2.3)"``."""
    head: dict[str, list[str]] = {}
    for (number, _, sentence), word in said.items():
        if HEADLINE.match(short_sentence(sentence)):
            head.setdefault(f"{short_sentence(sentence)}: {word}", []).append(number)
    return "; ".join(f"{name} ({', '.join(numbers)})" for name, numbers in head.items())


def in_brief(found: list[Claim], lost: frozenset[int] = frozenset()) -> list[str]:
    """Markdown lines: per setting that gives verdicts (not the sensitivity readings of :data:`VARIANT_SETTING`), how
    many of its seed sentences get each word (:func:`sentence_words` within the setting, Holm's correction read in:
    :func:`corrected`), and the word of its headline sentences on where QUICR ends (:data:`HEADLINE`), so that the
    answer can be read in a few lines before the sentences are named."""
    lines = []
    for label in SETTINGS:
        if label.endswith(VARIANT_SETTING):
            continue
        rows = [c for c in found if setting(c) == label]
        said = sentence_words(rows, corrected(lost))
        if not said:
            continue
        if set(said.values()) == {curves.NOT_TESTABLE}:
            # Why nothing could be tested, as the rows' evidence opens: "**not testable here**: the reason (…".
            reasons = dict.fromkeys(c.evidence.split(": ", 1)[-1].split(" (")[0] for c in rows
                                    if c.word == curves.NOT_TESTABLE)
            finding = ("; a finding on this reading of the seed's setting (these learners, their α and ε, the "
                       "square as the state), not a test of its sentences: Q-learning with no other agent ends below "
                       "uniformly random moves there" if label.startswith(GRID_SETTINGS[0]) and any(
                           LONE_FAILS in reason for reason in reasons) else "")
            lines.append(f"- *{label}*: {len(said)} sentence verdicts, every one {curves.NOT_TESTABLE} ("
                         + "; ".join(reasons) + finding + ").")
            continue
        counts: dict[str, int] = {}
        for word in said.values():
            counts[word] = counts.get(word, 0) + 1
        order = [w for w in (*curves.VERDICT_WORDS, MIXED) if w in counts] + sorted(
            w for w in counts if w not in (*curves.VERDICT_WORDS, MIXED))
        headline = where_quicr_ends(said)
        # The grid world's other reading of QUICR's counterfactual, where it says otherwise: beside, not instead.
        variant = (where_quicr_ends(sentence_words([c for c in found if setting(c) == label.replace(
            WHOLE_EPISODE_SETTING, VARIANT_SETTING)], corrected(lost))) if label.endswith(WHOLE_EPISODE_SETTING) else "")
        lines.append(f"- *{label}*: {len(said)} sentence verdicts, " + ", ".join(f"{counts[w]} {w}" for w in order)
                     + (f". Where QUICR ends: {headline}" if headline else "")
                     + (f" (with this package's current-step variant, a sensitivity reading: {variant})"
                        if variant and variant != headline else "") + ".")
    return lines


def in_short(found: list[Claim], lost: frozenset[int] = frozenset()) -> list[str]:
    """Markdown lines: one bullet per setting naming its seed sentences by verdict (:func:`sentences_by_setting`),
    the consistent first, so that what holds and what does not can be read without the table."""
    lines = []
    for label, by_word in sentences_by_setting(found, lost).items():
        others = [w for w in by_word if w not in (*curves.VERDICT_WORDS, MIXED)]
        order = [w for w in (*curves.VERDICT_WORDS, MIXED) if w in by_word] + sorted(
            others, key=lambda w: (w.startswith("set apart"), w))
        lines.append(f"- *{label}*: " + " ".join(f"**{w}**: " + "; ".join(by_word[w]) + "." for w in order))
    return lines


def setting_changes(found: list[Claim], lost: frozenset[int] | set[int]) -> tuple[list[str], int]:
    """The sentence verdicts, in the glance's unit (a sentence of one section in one setting), that Holm's correction
    changes (:func:`corrected`, ``lost``: the rows' ids): ``"sentence (number; setting): before → after"`` each, and
    how many such verdicts there are."""
    changed, cells = [], 0
    for label in SETTINGS:
        rows = [c for c in found if setting(c) == label]
        before, after = sentence_words(rows), sentence_words(rows, corrected(lost))
        cells += len(before)
        changed += [f"{short_sentence(sentence)} ({number}; {label}): {before[key]} → {after[key]}"
                    for key in before if before[key] != after[key] for number, _, sentence in [key]]
    return changed, cells


def sentence_list(found: list[Claim], word_of=lambda c: c.word) -> str:
    """Every seed sentence's verdict, the settings together (:func:`sentence_words`, rows read by ``word_of``), named
    under its word: ``**consistent**: QUICR ends highest (3); ... **mixed**: ...``."""
    by_word: dict[str, list[str]] = {}
    held = withheld_settings(found, word_of)
    for key, word in sentence_words(found, word_of).items():
        number, _, sentence = key
        note = (f", with {len(held[key])} setting{'s' if len(held[key]) > 1 else ''} withheld: "
                + "; ".join(held[key]) if key in held else "")
        by_word.setdefault(word, []).append(f"{short_sentence(sentence)} ({number}{note})")
    order = [w for w in (*curves.VERDICT_WORDS, MIXED) if w in by_word] + sorted(
        w for w in by_word if w not in (*curves.VERDICT_WORDS, MIXED))
    return " ".join(f"**{w}**: " + "; ".join(by_word[w]) + "." for w in order)


def holm_changes(found: list[Claim], lost: set[int]) -> str:
    """One sentence: how many sentence verdicts (:func:`sentence_words`) change when every verdict Holm's correction
    does not keep (``lost``: the rows' ids) is read as no verdict (:func:`corrected`), as the glance reads them, and
    which. The rows below keep the words their rules give, with the mark."""
    changed, cells = setting_changes(found, lost)
    text = (f"Read as **no verdict**, as the glance reads them (the rows below keep the words their rules give, "
            f"marked), the ‡ verdicts change {len(changed)} of the {cells} sentence verdicts by setting")
    return text + (": " + "; ".join(changed) if changed else "") + "."


def holm(p_values: list[float], alpha: float = curves.ALPHA) -> list[bool]:
    """Holm's step-down correction: which of ``p_values`` are kept at family-wise error ``alpha``.

    Sorted ascending, the i-th smallest (i = 1 … K) is kept while every p up to it is at most
    ``alpha / (K − i + 1)``; the first that is not, and all above it, are not kept. Returned in the input's order.
    """
    order = sorted(range(len(p_values)), key=lambda k: p_values[k])
    kept = [False] * len(p_values)
    for rank, k in enumerate(order):
        if p_values[k] > alpha / (len(p_values) - rank):
            break
        kept[k] = True
    return kept


def anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading's text: lower case, punctuation and symbols dropped, spaces to hyphens.

    Letters, digits and combining marks (Unicode categories L, N, M) stay, so "λ" and "v̂" do.
    """
    text = heading.strip().lower().replace("`", "")
    kept = "".join(ch for ch in text if ch in " -_" or unicodedata.category(ch)[0] in "LNM")
    return kept.replace(" ", "-")


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def _table_starts(lines: list[str], i: int) -> bool:
    """Whether a Markdown table's header row is ``lines[i]``: a row of cells over a separator row."""
    return lines[i].startswith("|") and i + 1 < len(lines) and bool(re.match(r"^\|(\s*:?-+:?\s*\|)+\s*$", lines[i + 1]))


def _is_evidence(header: str) -> bool:
    """A column that holds a claim's evidence: "measured here", "effect", or a difference ("QUICR − DL")."""
    return header in ("measured here", "effect") or "−" in header


def claims(markdown: str) -> list[Claim]:
    """Every row of every claim table in ``markdown``, in order, each with its nearest heading above it."""
    out: list[Claim] = []
    heading = number = ""
    lines = markdown.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        match = re.match(r"^#{1,4} (.+)$", line)
        if match:
            heading = match.group(1).strip()
            numbered = re.match(r"^(?:Appendix )?([0-9A-Z]+(?:\.[0-9]+)*)\.? ", heading)
            number = numbered.group(1) if numbered else number
        elif _table_starts(lines, i):
            names = _cells(line)
            header = [cell.lower() for cell in names]
            claim_at = next((k for k, cell in enumerate(header) if "claim" in cell), None)
            verdict_at = next((k for k, cell in enumerate(header) if cell.startswith("verdict")), None)
            i += 2
            while i < len(lines) and lines[i].startswith("|"):
                if claim_at is not None and verdict_at is not None:
                    row = _cells(lines[i])
                    if len(row) == len(header) and not row[verdict_at].startswith(REPEATED):
                        shown = [k for k in range(len(row)) if _is_evidence(header[k])]
                        context = [f"{names[k]}: {row[k]}" for k in range(len(row))
                                   if k not in (claim_at, verdict_at, *shown) and header[k] != "rule"]
                        evidence = "; ".join(row[k] if header[k] in ("measured here", "effect") else f"{names[k]}: {row[k]}"
                                             for k in shown)
                        # A header "seed's claim: X" names the claim, and its cells the case (e.g. the learning rule).
                        named = names[claim_at].split("claim:", 1)
                        claim = (f"{named[1].strip()}: {row[claim_at]}" if len(named) == 2 else row[claim_at]) \
                            + (f" ({'; '.join(context)})" if context else "")
                        sentence = (named[1].strip() if len(named) == 2 else row[claim_at].split(f" {VARIANT} ")[0])
                        out.append(Claim(heading, anchor(heading), claim, row[verdict_at], evidence, sentence, number))
                i += 1
            continue
        i += 1
    return out


#: The heading of the appendix that holds every claim row (:func:`rows_appendix`) and its anchor.
ROWS_HEADING = "Appendix C. The verdict table: every claim row, counted and corrected"
#: A table of the robustness grid's cell counts: its header's first four cells.
CELL_COUNTS = ["claim", "drivers", "roads", "holds in"]
#: A column header that names this project's extension (per_driver on the ring): compared, not judged.
EXTENSION = "this project's extension"


@dataclass(frozen=True)
class Tally:
    """What both the glance and the appendix read: the rows, the verdicts resting on a p, Holm's correction."""

    found: list[Claim]
    family: list[float]
    threshold: float
    tested: list[Claim]
    lost: list[Claim]

    @property
    def lost_ids(self) -> frozenset[int]:
        return frozenset(id(c) for c in self.lost)


def tally(markdown: str) -> Tally:
    """The claim rows of ``markdown`` and Holm's correction over every p they print, fixed before any verdict is
    read: a verdict is kept when the p it rests on is rejected in that family."""
    found = claims(markdown)
    tested = [c for c in found if c.rests_on is not None]
    family = test_family(found)
    rejected = holm(family)
    threshold = max((p for p, r in zip(family, rejected) if r), default=0.0)
    return Tally(found, family, threshold, tested, [c for c in tested if c.rests_on > threshold])


def test_family(found: list[Claim]) -> list[float]:
    """The p of every distinct test the rows print: a test printed in several rows of one section (the same
    comparison, interval and p, e.g. QUICR against random agents beside each claim that reads it) is one test of
    the family, not one per row."""
    seen: dict[tuple[str, str], list[float]] = {}
    for c in found:
        for part in c.evidence.split(";"):
            ps = [float(p) for p in _P_VALUE.findall(part)]
            if ps:
                seen.setdefault((c.heading, part.strip()), ps)
    return [p for ps in seen.values() for p in ps]


def _tables(markdown: str) -> list[tuple[list[str], list[list[str]]]]:
    """Every Markdown table of ``markdown``: its header cells and its rows' cells."""
    out = []
    lines = markdown.splitlines()
    i = 0
    while i < len(lines):
        if _table_starts(lines, i):
            header = _cells(lines[i])
            i += 2
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append(_cells(lines[i]))
                i += 1
            out.append((header, rows))
            continue
        i += 1
    return out


def judged_sentences(rows: list[Claim], word_of=lambda c: c.word) -> set[tuple[str, str, str]]:
    """The keys of :func:`sentence_words` (rows read by ``word_of``) with at least one substantive row that
    :func:`was_judged`."""
    return {(c.number, c.heading, c.sentence) for c in rows if set_apart(c) is None and was_judged(c, word_of)}


def grid_turns(found: list[Claim], word_of=lambda c: c.word) -> str:
    """One sentence: of the grid world's seed sentences judged in more than one of its settings, how many get
    different verdicts across them (the rows' words per :func:`sentence_words`, within each setting, read by
    ``word_of``), QUICR read as the seed defines it (:func:`counterfactual_turns` compares the variant). A setting
    counts for a sentence only where one of its rows was judged (:func:`judged_sentences`), as in the glance."""
    words: dict[tuple[str, str], dict[str, str]] = {}
    untestable: list[str] = []
    for label in (grid + WHOLE_EPISODE_SETTING for grid in GRID_SETTINGS):
        rows = [c for c in found if setting(c) == label]
        said = sentence_words(rows, word_of)
        if said and set(said.values()) == {curves.NOT_TESTABLE}:
            # A setting where nothing is testable says no verdict differs from another's: left out of the count.
            untestable.append(label)
            continue
        judged = judged_sentences(rows, word_of)
        for key, word in said.items():
            if key in judged:
                number, _, sentence = key
                words.setdefault((number, short_sentence(sentence)), {})[label] = word
    several = {key: by for key, by in words.items() if len(by) > 1}
    if not several:
        return ""
    turning = [key for key, by in several.items() if len(set(by.values())) > 1]
    left_out = (f" Left out of the count, as every sentence there is {curves.NOT_TESTABLE}: "
                + "; ".join(f"*{label}*" for label in untestable) + "." if untestable else "")
    return (f"*The grid world's answer depends on its setting*: {len(turning)} of the {len(several)} seed sentences "
            "that section 2 judges in more than one setting (the learners' state, the discount, the token pay; QUICR as the "
            "seed defines it), counting only the settings that judged the sentence (with Holm's correction read in, a row "
            "rule 1 withholds or one not testable there is not judged), get different verdicts across them; "
            "section 2 opens with them side by side." + left_out)


def counterfactual_turns(found: list[Claim], word_of=lambda c: c.word) -> str:
    """One sentence: of the grid world's seed sentences judged with both of QUICR's counterfactuals in one setting
    (:func:`sentence_words` within each, rows read by ``word_of``), how many this package's current-step variant
    would give another verdict than the seed's definition, and which (seed's definition → variant). A sentence counts
    only where both readings judged it (:func:`judged_sentences`), as :func:`grid_turns` counts."""
    pairs, changed = 0, []
    for grid in GRID_SETTINGS:
        seed_rows = [c for c in found if setting(c) == grid + WHOLE_EPISODE_SETTING]
        variant_rows = [c for c in found if setting(c) == grid + VARIANT_SETTING]
        seed, variant = sentence_words(seed_rows, word_of), sentence_words(variant_rows, word_of)
        both = judged_sentences(seed_rows, word_of) & judged_sentences(variant_rows, word_of)
        for key in seed.keys() & variant.keys() & both:
            pairs += 1
            if seed[key] != variant[key]:
                number, _, sentence = key
                changed.append((grid, number, f"{short_sentence(sentence)} ({number}; {grid}): {seed[key]} → "
                                              f"{variant[key]}"))
    if not pairs:
        return ""
    return (f"*QUICR's counterfactual* (a sensitivity reading, not the sentences' verdicts): of the {pairs} grid-world "
            "sentence verdicts that a setting judges with both counterfactuals (rows judged under both, as above), "
            "this package's current-step variant "
            f"gives another word than the seed's definition in {len(changed)}" + (
                " (the seed's definition → the variant): " + "; ".join(t for *_, t in sorted(changed)) if changed
                else "") + ".")


#: What opens the evidence of a row whose setting's single-agent control fails (section 2's ``Control.reason``).
LONE_FAILS = "the single-agent control of this setting fails"
#: What closes the evidence of a row whose setting's single-agent control ends below one random walker by less than
#: rule 3's margin (section 2's ``Control.short_note``): the setting is judged, on a knife edge.
SHORT_CONTROL = "the single-agent control of this setting ends below one random walker by less than rule 3's margin"


def control_margin_turns(found: list[Claim], word_of=lambda c: c.word) -> str:
    """One sentence: the sentence verdicts (per setting, :func:`sentence_words` read by ``word_of``) that would
    change if every row whose setting's control ends below the walker by less than the margin (:data:`SHORT_CONTROL`)
    were not testable too, the guard's margin read at 0: how much the grid world's words rest on that margin."""
    edge = [c for c in found if SHORT_CONTROL in c.evidence]
    if not edge:
        return ""
    strict = {id(c) for c in edge}

    def strict_word(c: Claim) -> str:
        return curves.NOT_TESTABLE if id(c) in strict else word_of(c)

    changed = []
    for label in dict.fromkeys(setting(c) for c in edge):
        rows = [c for c in found if setting(c) == label]
        before, after = sentence_words(rows, word_of), sentence_words(rows, strict_word)
        for (number, heading, sentence), word in before.items():
            if after[(number, heading, sentence)] != word:
                changed.append(f"{short_sentence(sentence)} ({number}; {label}): {word} → "
                               f"{after[(number, heading, sentence)]}")
    return (f"*The control's margin* (a sensitivity reading, not the sentences' verdicts): {len(edge)} claim rows "
            "stand in a setting whose single-agent control ends below one random walker by less than rule 3's margin "
            "(judged, as section 2's guard reads it); set aside as not testable too, with the margin at 0, they "
            f"would change {len(changed)} sentence verdicts" + (": " + "; ".join(changed) if changed else "") + ".")


def sensitivity_turns(found: list[Claim]) -> list[str]:
    """Bullets: each seed sentence whose sensitivity readings (rows :func:`set_apart` calls *sensitivity*: another
    reading of a definition) give other words than its verdict in the same setting (a verdict that is not mixed),
    each reading named by what its claim says that the verdict rows' claims do not, so that what the verdict turns
    on is read beside it."""
    def parts(c: Claim) -> list[str]:
        return [p.strip() for p in c.claim.split(VARIANT, 1)[-1].split(";")] if VARIANT in c.claim else []

    out = []
    for label in SETTINGS:
        rows = [c for c in found if setting(c) == label]
        for (number, heading, sentence), word in sentence_words(rows).items():
            if word == MIXED:
                continue
            same = [c for c in rows if (c.number, c.heading, c.sentence) == (number, heading, sentence)]
            shared = {p for c in same if set_apart(c) is None for p in parts(c)}
            readings = [c for c in same if set_apart(c) == "sensitivity"]
            if any(c.word != word for c in readings):
                said = "; ".join(f"{', '.join(p for p in parts(c) if p not in shared) or c.claim}: {c.word}"
                                 for c in readings)
                out.append(f"*It turns on a reading*: {short_sentence(sentence)} ({number}; {label}) is {word}; "
                           f"read otherwise ({SENSITIVITY.rstrip(':')}): {said}.")
    return out


def robustness_counts(markdown: str) -> list[str]:
    """Bullets: each claim of the robustness grid's cell-count table (:data:`CELL_COUNTS`) at the size whose seeds
    rule 1 accepts, with the cells where it holds on each road set, so that a verdict of the default cell can be
    read against the 45 cells around it."""
    out = []
    for header, rows in _tables(markdown):
        if [h.lower() for h in header[:4]] != CELL_COUNTS:
            continue
        counts: dict[str, list[str]] = {}
        for row in rows:
            if len(row) < 4:
                continue
            # The claim without its rule's statement, but with the name of its test where the table reads a
            # claim two ways ("Local Q rises, then falls (rule 4)" and "(a looser test)").
            named = re.match(r"^(.*?)\s*\(([^:;()]*)[:;]", row[0])
            claim = f"{named.group(1)} ({named.group(2).strip()})" if named else re.sub(r"\s*\(.*$", "", row[0])
            counts.setdefault((claim, row[1]), []).append(f"{row[3]} ({row[2]} roads)")
        sizes = sorted({size for _, size in counts}, key=lambda x: int(x) if x.isdigit() else 0)
        if not sizes:
            continue
        size = sizes[0]
        out.append(f"*Across the robustness grid* (section 8, {size} drivers, cells of α, ε and T; the larger size "
                   "has fewer seeds than rule 1 asks; cell counts, each cell's test uncorrected for the 45 cells, "
                   "and a sentence's verdict above is the default cell's): each claim holds in")
        seen = set()
        for (claim, at), said in counts.items():
            if at == size and claim not in seen:
                seen.add(claim)
                out.append(f"  - {claim}: " + ", ".join(said))
    return out


def extensions(markdown: str) -> list[str]:
    """Bullets: the comparisons of this project's extensions (a column header naming :data:`EXTENSION`), each with
    its first measurement, compared and not judged."""
    out = []
    for header, rows in _tables(markdown):
        at = next((k for k, h in enumerate(header) if EXTENSION in h), None)
        shown = next((k for k, h in enumerate(header) if h == "measured here"), None)
        if at is None or shown is None:
            continue
        for row in rows:
            if len(row) == len(header):
                context = "; ".join(f"{header[k]} {row[k]}" for k in range(len(row)) if k not in (at, shown))
                out.append(f"*Beside the seed's learners* ({EXTENSION}, compared, not judged; {context}): "
                           f"{row[at]}: {row[shown].split(';')[0]}")
    return out


def section(markdown: str, *, report_name: str = "") -> str:
    """The verdicts up front (``markdown``: the assembled report without this section and :func:`rows_appendix`):
    the answer by setting, where it turns, and the sentences counted; the rows are in the appendix.

    ``report_name`` prefixes the links (empty: links within the same file).
    """
    t = tally(markdown)
    lines = ["## Verdicts at a glance", ""]
    if not t.found:
        return "\n".join(lines + ["No claim table in this report.", ""])
    rows_link = f"[appendix C]({report_name}#{anchor(ROWS_HEADING)})"
    changed, cells = setting_changes(t.found, t.lost_ids)
    holm = corrected(t.lost_ids)
    turns = [grid_turns(t.found, holm), counterfactual_turns(t.found, holm), control_margin_turns(t.found, holm),
             *sensitivity_turns(t.found),
             *robustness_counts(markdown), *extensions(markdown)]
    pooled = verdict_rows(t.found)
    lines += [
        "The seed's sentences, each judged in the claim tables of its section by the rules of "
        f"[Definitions and verdict rules]({report_name}#definitions-and-verdict-rules), gathered here at each assembly "
        "(`analysis/verdicts.py`, so this says what the sections say). A sentence counts once per section and "
        f"setting, with the verdict of its rows; every row, with its evidence, and the multiplicity correction are in "
        f"{rows_link}, the verdict table.", "",
        "**In brief.** Per setting, how many of its seed sentences (one sentence of one section) get each word, with "
        "Holm's correction read in, and where QUICR ends; in the grid world with QUICR as the seed defines it (this "
        "package's current-step variant, a sensitivity reading, is named below):", "",
        *in_brief(t.found, t.lost_ids), "",
        "**One screen: each seed sentence in each setting** (the words of the answer below, coded; the settings "
        "are numbered in the order of the tables below):", "",
        *sentence_matrix(t.found, t.lost_ids), "",
        "**The answer, by setting.** The seed sentences of the substantive rows, by verdict, with Holm's correction "
        "read in (a row whose verdict rests on a p the correction does not keep counts as not judged, as do rows rule "
        "1 withholds and rows not testable in their setting, whose sentence takes the verdict of the rows judged); "
        "*mixed* where the judged rows of one sentence (its variants, cases or a test that cannot decide) disagree; ‡ "
        "where the correction changed the sentence's verdict:", "",
        *in_short(t.found, t.lost_ids), "",
        "**Where the answer turns.**", "",
        *[f"- {line}" if not line.startswith("  - ") else line for line in turns if line],
        f"- *Multiplicity*: {len(t.lost)} of the {len(t.tested)} verdicts that rest on a printed p are not kept by "
        f"Holm's correction (‡); read as no verdict, as above, they change {len(changed)} of the {cells} sentence "
        "verdicts by setting" + (" (uncorrected → corrected): " + "; ".join(changed) if changed else "") + ".", "",
        "**Per sentence, the settings together**, with Holm's correction read in, and in the grid world with QUICR "
        "as the seed defines it (the rows of this package's current-step variant, a sensitivity reading, count in "
        "their own settings, above and below, not here). "
        + sentence_tally(pooled, named=False, word_of=corrected(t.lost_ids)) + " "
        + sentence_list(pooled, corrected(t.lost_ids)), "",
        f"**Per setting.** The same sentences counted in each setting that judges them, as in the answer above "
        f"({cells} verdicts by setting):", "",
        *sentence_setting_table(t.found, corrected(t.lost_ids)), "",
    ]
    return "\n".join(lines)


#: A sentence's "(rule: ...)" naming, left out of the one-screen matrix (its rows in the sections name it).
_RULE_NAMED = re.compile(r"\s*\(rule:[^()]*\)")
#: The codes of the one-screen matrix (:func:`sentence_matrix`): a word not listed is printed in full.
SHORT_WORDS = {"consistent": "C", "partly consistent": "P", "not consistent": "NC", "no verdict": "NV",
               curves.NOT_TESTABLE: "NT", MIXED: "M", "not judged (lane-change execution check)": "NJ"}


def sentence_matrix(found: list[Claim], lost: frozenset[int]) -> list[str]:
    """Markdown lines: one row per seed sentence (a sentence of one section, in the report's order), one column per
    setting that judges any, each cell the sentence's word there (:func:`sentence_words`, Holm's correction read in;
    ‡ where it changed the word), coded by :data:`SHORT_WORDS`, then the legend of columns and codes."""
    labels = [label for label in SETTINGS if any(setting(c) == label for c in found)]
    codes = {label: f"S{k}" for k, label in enumerate(labels, start=1)}
    cells: dict[tuple[str, str], dict[str, str]] = {}
    for label in labels:
        rows = [c for c in found if setting(c) == label]
        before, after = sentence_words(rows), sentence_words(rows, corrected(lost))
        for (number, heading, sentence), word in after.items():
            mark = " ‡" if before[(number, heading, sentence)] != word else ""
            cells.setdefault((number, sentence), {})[codes[label]] = SHORT_WORDS.get(word, word) + mark

    def place(key: tuple[str, str]) -> tuple[int, ...]:
        return tuple(int(part) for part in re.findall(r"\d+", key[0]))

    order = sorted(cells, key=place)  # stable: within a section, the order the settings, then their rows, give
    lines = ["| seed sentence (section) | " + " | ".join(codes.values()) + " |",
             "|---|" + "---|" * len(codes)]
    lines += [f"| {_RULE_NAMED.sub('', sentence)} ({number}) | " + " | ".join(cells[(number, sentence)].get(code, "")
                                                     for code in codes.values()) + " |"
              for number, sentence in order]
    legend = "; ".join(f"{code}: {label}" for label, code in codes.items())
    words = ", ".join(f"{code} {word}" for word, code in SHORT_WORDS.items())
    return lines + ["", f"Columns: {legend}. Words: {words}; an empty cell: the setting does not judge the sentence."]


def rows_appendix(markdown: str, *, report_name: str = "") -> str:
    """Every claim row of ``markdown`` (the assembled report without the verdict sections), counted by setting and
    kind, with the multiplicity correction, as the appendix :data:`ROWS_HEADING`."""
    t = tally(markdown)
    found, tested, lost, family, threshold = t.found, t.tested, t.lost, t.family, t.threshold
    lines = [f"## {ROWS_HEADING}", ""]
    if not found:
        return "\n".join(lines + ["No claim table in this report.", ""])
    kept = {id(c): id(c) not in t.lost_ids for c in tested}
    counts: dict[str, int] = {}
    for c in found:
        counts[c.word] = counts.get(c.word, 0) + 1
    words = [w for w in curves.VERDICT_WORDS if w in counts]
    others = sorted((w for w in counts if w not in curves.VERDICT_WORDS), key=lambda w: -counts[w])
    judged = sum(counts[w] for w in words)
    own = sum(1 for c in found if c.sentence.startswith(PROJECT_READING))
    rows_tally = (f"{judged} of the {len(found)} rows have a verdict word of the rules: "
                  + ", ".join(f"{counts[w]} {w}" for w in words) + "."
                  + (f" {own} of these {judged} rows, counted among them, test this project's own readings, not the "
                     "seed's sentences." if own else ""))
    if others:
        rows_tally += (f" The other {len(found) - judged} use the other words of the Scope: "
                       + ", ".join(f"{counts[w]} {w}" for w in others) + ".")
    asserting = sum(1 for c in found if c.word in ASSERTING)
    denying = sum(1 for c in found if c.word == DENYING)
    n_asserting = sum(1 for c in tested if c.word in ASSERTING)
    n_denying = len(tested) - n_asserting
    changes = holm_changes(found, set(t.lost_ids))
    exact_floor = 2 / 2 ** 10
    lines += [
        "Every row of every claim table of the report, gathered (`analysis/verdicts.py`, at each assembly); "
        f"[Verdicts at a glance]({report_name}#verdicts-at-a-glance) counts them per sentence. " + rows_tally, "",
        "**By setting.** The rows counted by what they test: the grid world's settings (the learners' state, the "
        "discount, the token pay), the abstract road model, and the SUMO test beds, since a verdict under one says "
        "nothing of another. A row is one comparison, so a setting judged at two discounts or with two scores counts "
        "its sentences in rows once for each; the glance counts sentences instead. Each grid setting's rows whose "
        "QUICR is removed for the whole episode (the seed's definition, Sec. 3.3) count apart, before the rows of this "
        "package's current-step variant:", "",
        *setting_table(found), "",
        apart_tally(found) + " The substantive rows by setting (the verdict words are the sections', unchanged; only "
        "the rows set apart are left out):", "",
        *setting_table([c for c in found if set_apart(c) is None], apart=False), "",
        f"**Multiplicity.** Each claim is tested at α = {curves.ALPHA}. A verdict *rests on* a p whichever way it "
        "points. One that asserts (consistent, partly consistent, holds) rests on the largest p below α among the "
        "tests in its row that support it, the weakest of the tests it needs (a p printed beside a comparison that "
        "failed, e.g. one \"not shown above 0 by rule 2\", supports nothing and is not read; a partly consistent "
        "verdict asserts the part that holds, so it rests on that part's tests, and the test that fails its other "
        "part is not read, as beside any asserting verdict). One that denies (not "
        "consistent) rests on a p only where its rule needs a test significantly against the sentence to deny "
        "rather than withhold (rule 2's comparison significantly against the sentence where the favoured learner's "
        "learned test cannot decide, the row marked *against the sentence*; a favoured learner significantly below "
        "its random level; rule 3's significant difference beyond ±0.04), and then on the smallest such p; one that "
        "is not consistent where a test failed rests on none. A verdict is marked *borderline* (†) when the p it "
        f"rests on is at least {BORDERLINE}. {len(tested)} verdicts rest on a printed p: {n_asserting} of the "
        f"{asserting} asserting verdicts (the others rest on medians, ratios or CIs alone) and {n_denying} of the "
        f"{denying} not consistent ones. **Holm's step-down correction** over every distinct test the table prints "
        f"({len(family)} tests: every p the evidence column below prints, where an evidence clause (the text between "
        "two semicolons) printed in several rows of one section counts once; "
        f"family-wise error {curves.ALPHA}; it rejects those up to p = {threshold:.2g}) keeps {len(tested) - len(lost)} "
        "of those verdicts"
        + (f"; the {len(lost)} it does not keep are marked ‡ (they rest on p = "
           + ", ".join(f"{p:.2g}" for p in sorted(c.rests_on for c in lost)) + ")" if lost else ", every one")
        + (f"; among them every verdict that rests on the exact test at 10 seeds, whose floor {2 / 2 ** 10:.2g} is "
           f"above the family's threshold: more seeds, not another test, would keep them"
           if any(abs(c.rests_on - 2 / 2 ** 10) < 1e-4 for c in lost) and threshold < 2 / 2 ** 10 else "")
        + f". Read over the verdict-bearing tests alone (the p each of the {len(tested)} verdicts rests on, a "
        f"smaller family), Holm's correction keeps {sum(holm([c.rests_on for c in tested]))} of them. "
        "A no verdict row rests on no test and is not corrected. " + changes + " "
        f"The smallest printable p, the *p floor*, is defined in [Definitions and verdict rules]"
        f"({report_name}#definitions-and-verdict-rules): {RESAMPLING_FLOOR:g} above {EXACT_LIMIT} seeds (a resampling "
        f"floor, not a measured probability), 2/2ⁿ up to {EXACT_LIMIT} ({exact_floor:.2g} at 10 seeds).", "",
        "| seed's claim | verdict | evidence (effect, 95 % CI, test) | section |",
        "|---|---|---|---|",
    ]
    for c in found:
        mark = (" †" if c.borderline else "") + (" ‡" if c.rests_on is not None and not kept[id(c)] else "")
        evidence = c.evidence or "—"
        lines.append(f"| {c.claim} | {c.verdict}{mark} | {evidence} | [{c.heading}]({report_name}#{c.anchor}) |")
    borderline = [c for c in found if c.borderline]
    lines += ["", (f"Borderline (†): {len(borderline)} of {len(found)}. " if borderline else
                   f"No verdict rests on a p between {BORDERLINE} and {curves.ALPHA}. ")
              + f"Not kept by Holm's correction (‡): {len(lost)} of {len(tested)}.", ""]
    return "\n".join(lines)
