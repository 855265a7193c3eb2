"""The ways an equilibrium solve can fail, shared by every solver of the static stage."""

from __future__ import annotations


class NoConvergence(RuntimeError):
    """A Newton, descent or continuation that did not reach a balanced state."""


class Runaway(NoConvergence):
    """A descent whose volume passed its V_max: no stable state below it (the run's runaway)."""
