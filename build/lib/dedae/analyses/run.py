"""One entry to every analysis: a Scene in, a Result out."""

from __future__ import annotations

from dedae.analyses.curve import run_curve
from dedae.analyses.observer import SILENT, Observer
from dedae.analyses.quasistatic import run_quasistatic
from dedae.analyses.result import Result
from dedae.analyses.transient import run_transient

DRIVERS = {"transient": run_transient, "quasistatic": run_quasistatic, "curve": run_curve}


def run_scene(scene, observer: Observer = SILENT) -> Result:
    """Run a scene with the driver its analysis asks for."""
    return DRIVERS[scene.analysis](scene, observer)
