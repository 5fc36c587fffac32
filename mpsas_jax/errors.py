"""The errors and warnings a run raises."""

from __future__ import annotations

__all__ = ["SimulationError", "CGConvergenceWarning"]


class SimulationError(RuntimeError):
    """A run produced an invalid state (NaN, escaped particle, unconverged solve).

    Attributes:
      last_good_state: the state at the end of the last chunk that passed every check.
    """

    def __init__(self, message, last_good_state=None):
        super().__init__(message)
        self.last_good_state = last_good_state


class CGConvergenceWarning(RuntimeWarning):
    """A pressure solve ended above the configured residual (``on_cg_failure='warn'``)."""
