"""The markers that delimit REPORT.md's sections: finding the sections, and putting a study's section between its own."""

from __future__ import annotations

import re
from pathlib import Path


def insert_between(report: Path, section: str, start: str, end: str, *, before: str) -> None:
    """Replace the text from ``start`` to ``end`` in ``report`` by ``section`` (which carries the markers).

    Where the markers are absent the section goes just before the heading ``before``
    (e.g. ``"## 7."``), or at the end of the report if that heading is absent too.
    """
    text = report.read_text(encoding="utf-8")
    heading = "\n" + before
    if start in text and end in text:
        head, rest = text.split(start, 1)
        tail = rest.split(end, 1)[1].lstrip("\n")
        text = head + section + "\n" + tail
    elif heading in text:
        head, tail = text.split(heading, 1)
        text = head.rstrip("\n") + "\n\n" + section + heading + tail
    else:
        text = text.rstrip("\n") + "\n\n" + section
    report.write_text(text, encoding="utf-8")


def start_marker(key: str) -> str:
    return f"<!-- section:{key} -->"


def end_marker(key: str) -> str:
    return f"<!-- /section:{key} -->"


def split_sections(text: str) -> dict[str, str]:
    """The marker-delimited sections of a report, by key (markers excluded)."""
    out = {}
    for match in re.finditer(r"<!-- section:([a-z0-9_]+) -->\n(.*?)<!-- /section:\1 -->", text, flags=re.S):
        out[match.group(1)] = match.group(2)
    return out

