"""The report's sections, one module each, in the order of ``analysis.make_report.SECTIONS``.

Each module exposes ``section(ctx: analysis.text.Context) -> str``: from the study data to the
section's markdown, saving its figures under ``ctx.out / "figures"``. No section imports the
builder (``analysis/make_report.py``), which only runs the list.
"""
