"""A progress bar for long runs: runs done, episodes/s and ETA on a terminal; silent otherwise."""

from __future__ import annotations

import sys


class Progress:
    """Counts trial-episodes (the bar) and finished runs (its postfix).

    Args:
        total: trial-episodes to do.
        runs: runs to do.
        label: shown before the bar.
        enabled: force on/off; by default on only when stderr is a terminal.
    """

    def __init__(self, *, total: int, runs: int, label: str = "", enabled: bool | None = None):
        self.total_runs = runs
        self.done_runs = 0
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._bar = None
        if self.enabled and total > 0:
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=label, unit="ep", unit_scale=True, dynamic_ncols=True,
                             smoothing=0.1, file=sys.stderr)
            self._postfix()

    def advance(self, episodes: int) -> None:
        """Count ``episodes`` more finished trial-episodes."""
        if self._bar is not None:
            self._bar.update(episodes)

    def runs_done(self, count: int) -> None:
        """Count ``count`` more finished runs."""
        self.done_runs += count
        self._postfix()

    def _postfix(self) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(f"runs {self.done_runs}/{self.total_runs}")

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.close()
