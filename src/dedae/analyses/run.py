"""One entry to every analysis: a Scene in, a Result out."""

from __future__ import annotations

from dedae.analyses.blas import one_blas_thread
from dedae.analyses.curve import run_curve
from dedae.analyses.extrapolation import not_extrapolated, run_extrapolated
from dedae.analyses.observer import SILENT, Observer
from dedae.analyses.quasistatic import run_quasistatic
from dedae.analyses.result import Result
from dedae.analyses.transient import run_transient

DRIVERS = {"transient": run_transient, "quasistatic": run_quasistatic, "curve": run_curve}


def run_scene(scene, observer: Observer = SILENT) -> Result:
    """Run a scene with the driver its analysis asks for; with ``numerics.extrapolation: richardson`` a run in
    time of a viscoelastic membrane runs on N and 2N cells, extrapolated (:mod:`dedae.analyses.extrapolation`).
    BLAS runs on one thread meanwhile (:mod:`dedae.analyses.blas`)."""
    driver = DRIVERS[scene.analysis]
    with one_blas_thread():  # small dense solves: BLAS threads only contend (analyses/blas.py)
        if scene.extrapolation != "richardson":
            return driver(scene, observer)
        if scene.analysis != "transient" or scene.material.n_branches == 0:
            result = driver(scene, observer)  # a quasi-static path has no common instants to combine
            return not_extrapolated(result, "not applied: a hyperelastic membrane follows a quasi-static path")
        return run_extrapolated(scene, driver, observer)

