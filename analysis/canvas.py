"""matplotlib's pyplot for the report's figures, on the Agg backend: drawn into files, never shown.

The package's own figures (:mod:`quicr_traffic.plots`) draw on canvases of their own and never
import pyplot; the report's builders are scripts of their own process, where one backend for
the whole process is what they want.
"""

from __future__ import annotations


def pyplot():
    """``matplotlib.pyplot``, with the Agg backend selected first."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
