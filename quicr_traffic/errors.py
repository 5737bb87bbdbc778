"""The project's error hierarchy.

Every error the library raises on purpose derives from :class:`QuicrError`, so a
caller can catch the whole family with one ``except``. The CLI turns these into
a one-line message and exit status 2; anything else is a bug and keeps its
traceback.
"""

from __future__ import annotations


class QuicrError(Exception):
    """Base class of every error quicr-traffic raises on purpose."""


class ConfigError(QuicrError, ValueError):
    """An argument or configuration value is invalid (names the argument and value)."""


class ScenarioError(ConfigError):
    """A scenario file is missing, malformed, or holds an invalid key or value."""


class SimulatorError(QuicrError, RuntimeError):
    """The SUMO simulator failed, or was used against its one-simulation-per-process rule."""


class DependencyError(QuicrError, ImportError):
    """An optional dependency is missing; the message says what to install."""


class OutputError(QuicrError):
    """The results folder cannot be used: another run holds it, it is not this tool's, or writing failed."""
