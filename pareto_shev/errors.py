"""Exception hierarchy of pareto-shev.

Every error raised for bad user input is a :class:`ConfigError` (a ``ValueError``) whose
message is one line naming the field and the bad value; the CLI prints it and exits 2.
"""

from __future__ import annotations


class ParetoShevError(Exception):
    """Base class of every error raised on purpose by pareto-shev."""


class ConfigError(ParetoShevError, ValueError):
    """A scenario, cycle, weight or sweep definition is invalid."""


class CycleError(ConfigError):
    """A driving cycle file is missing, malformed or physically invalid."""


class SolverError(ParetoShevError, RuntimeError):
    """The optimisation back end failed in a way the caller must handle."""
