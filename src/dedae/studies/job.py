"""One job: a validated config run to its HDF5 archive, checkpointed on the way.

Shared by ``dedae run``, the sweep's workers and the paper's figures: the archive is written atomically every
``output.flush_seconds`` with status ``interrupted``, so a run killed at any moment leaves a readable archive of
what was computed, and once more at the end with the run's own status.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from typing import Callable

from dedae.analyses.observer import SILENT, Observer
from dedae.analyses.result import Result
from dedae.io import archive
from dedae.studies.progress import Progress

log = logging.getLogger(__name__)


class FinalWriteError(OSError):
    """The run finished but its archive could not be written (disk full, folder gone): ``result`` is the run."""

    def __init__(self, err: OSError, result: Result):
        super().__init__(err.errno, err.strerror or str(err))
        self.result = result


def run_config(cfg, observer: Observer = SILENT) -> Result:
    """Run a validated config (:class:`dedae.io.config.Config`) and return its Result (carrying ``cfg`` as
    ``Result.config``); nothing is written."""
    from dedae.analyses.run import run_scene  # at call time: the solvers are heavy
    from dedae.analyses.scene import scene_from

    return dataclasses.replace(run_scene(scene_from(cfg), observer), config=cfg)


class JobObserver(Observer):
    """The observer of a job: progress on a :class:`Progress`, the archive written at most every
    ``flush_seconds`` (a checkpoint that cannot be written is told to ``warn`` once; the run goes on), and the
    stop flag polled from ``should_stop``."""

    def __init__(self, write: Callable[[Result], None], flush_seconds: float, progress: Progress | None = None,
                 should_stop: Callable[[], bool] | None = None, warn: Callable[[str], None] | None = None):
        self.write = write
        self.flush_seconds = flush_seconds
        self.progress = progress
        self._should_stop = should_stop
        self.warn = warn
        self.last_flush = time.monotonic()
        self.warned = False

    def step(self, t, t_end, n_events):
        if self.progress is not None:
            self.progress.update(float(t), float(t_end), f"t = {float(t):.4g} / {float(t_end):g}  events: "
                                                         f"{int(n_events)}")

    def checkpoint(self, partial) -> None:
        if time.monotonic() - self.last_flush < self.flush_seconds:
            return
        try:
            self.write(dataclasses.replace(partial(), status="interrupted"))
            log.debug("checkpoint written")
        except Exception as e:  # a failing checkpoint must not kill the run; the final write will report
            if self.warn is not None and not self.warned:
                self.warn(f"checkpoint not written ({e})")
                self.warned = True
        self.last_flush = time.monotonic()

    def should_stop(self) -> bool:
        return self._should_stop is not None and bool(self._should_stop())


def run_to_archive(cfg, path: str, provenance: dict, progress: Progress | None = None, should_stop=None,
                   warn=None) -> Result:
    """Run ``cfg`` (a dedae.io.config.Config) and write its archive to ``path``; returns the Result.

    ``warn(text)`` is told once if a checkpoint cannot be written (the run goes on; the final write raises).
    A stop requested through ``should_stop`` turns a finished-looking status into ``interrupted``."""
    def write(result: Result) -> None:
        archive.write(result, path, cfg.yaml, provenance)

    observer = JobObserver(write, float(cfg.get("output.flush_seconds")), progress, should_stop, warn)
    log.info(f"run {cfg.name}: {cfg.get('analysis')}, {cfg.get('numerics.cells')} cells, rtol "
             f"{cfg.get('numerics.rtol'):g}, {cfg.get('numerics.linear_solver')} solver -> {path}")
    t0 = time.monotonic()
    result = run_config(cfg, observer)
    if observer.should_stop() and not str(result.status).startswith(("failed", "interrupted")):
        result = dataclasses.replace(result, status="interrupted")
    solver = result.solver
    steps = f", {solver.steps} solver steps" if solver is not None and solver.steps else ""
    log.info(f"run {cfg.name}: {result.status} after {time.monotonic() - t0:.3g} s{steps}, "
             f"{len(result.events)} events")
    for e in result.events:
        log.debug(f"event {e.kind} at t = {e.t:.6g}, phi = {e.phi:.6g}")
    try:
        write(result)
    except OSError as e:
        raise FinalWriteError(e, result) from e
    return result
