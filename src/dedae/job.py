"""One run from a validated config to its HDF5 archive, checkpointed on the way.

Shared by ``dedae run`` and the sweep's workers: the archive is written atomically every
``output.flush_seconds`` with status ``interrupted``, so a run killed at any moment leaves a readable
archive of what was computed, and once more at the end with the run's own status.
"""

from __future__ import annotations

import dataclasses
import time

from dedae import archive
from dedae.result import Result


class FinalWriteError(OSError):
    """The run finished but its archive could not be written (disk full, folder gone): ``result`` is the run."""

    def __init__(self, err: OSError, result: Result):
        super().__init__(err.errno, err.strerror or str(err))
        self.result = result


def run_to_archive(cfg, path: str, provenance: dict, progress=None, should_stop=None, warn=None) -> Result:
    """Run ``cfg`` (a dedae.config.Config) and write its archive to ``path``; returns the Result.

    ``warn(text)`` is told once if a checkpoint cannot be written (the run goes on; the final write raises).
    A stop requested through ``should_stop`` turns a finished-looking status into ``interrupted``."""
    from dedae import api  # at call time: the solvers are heavy (and tests stand in a fake)

    flush = float(cfg.get("output.flush_seconds"))
    last = {"t": time.monotonic(), "warned": False}

    def checkpoint(partial: Result) -> None:
        now = time.monotonic()
        if now - last["t"] < flush:
            return
        try:
            archive.write(dataclasses.replace(partial, status="interrupted"), path, cfg.yaml, provenance)
        except Exception as e:  # a failing checkpoint must not kill the run; the final write will report
            if warn is not None and not last["warned"]:
                warn(f"checkpoint not written ({e})")
                last["warned"] = True
        last["t"] = time.monotonic()

    result = api.run(cfg, progress=progress, checkpoint=checkpoint, should_stop=should_stop)
    if should_stop is not None and should_stop() and not str(result.status).startswith(("failed", "interrupted")):
        result = dataclasses.replace(result, status="interrupted")
    try:
        archive.write(result, path, cfg.yaml, provenance)
    except OSError as e:
        raise FinalWriteError(e, result) from e
    return result
