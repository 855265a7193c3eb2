"""What a run reports to and asks of whoever started it: progress, checkpoints, stop requests.

One object, handed to a run once (as py-pde's trackers are): the drivers call :meth:`Observer.step` and
:meth:`Observer.checkpoint` (with a factory of the partial result, called only when the observer wants one)
after each solver step or continuation point, and poll :meth:`Observer.should_stop`. The default does nothing; the job runner's
observer prints progress, writes the archive every ``output.flush_seconds`` and honours signals.
"""

from __future__ import annotations

from typing import Callable


class Observer:
    """A run's observer that observes nothing (subclass it, or use :class:`dedae.studies.job.JobObserver`)."""

    def step(self, t: float, t_end: float, n_events: int) -> None:
        """The run reached t of t_end (time, or the voltage path's label) with n_events events so far."""

    def checkpoint(self, partial: Callable) -> None:
        """``partial()`` builds the result computed so far (status ``interrupted``), if the observer wants it."""

    def should_stop(self) -> bool:
        """True when the run should end as ``interrupted`` at the next safe point."""
        return False


#: the observer of a run nobody watches
SILENT = Observer()
