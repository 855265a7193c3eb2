"""numerics.accuracy delivers the error it promises (slow: a Richardson reference per scene)."""

import pytest

from dedae.bench import scenes
from dedae.bench.work_precision import reference


@pytest.mark.slow
@pytest.mark.parametrize("name", ["S1", "S2", "S4", "S5"])
@pytest.mark.parametrize("accuracy", [1e-3, 1e-5])
def test_accuracy_is_delivered_in_V(name, accuracy):
    """Asked 1e-3 (one grid) and 1e-5 (Richardson from 40/80 cells), the error in V is within the request on the
    scenes the error model was calibrated on (S1, S2, S4) and on S5, which it was not (docs/numerics.md)."""
    ref = reference(name, ns=(100, 200, 400), rtol=1e-9, outdir=None, log=lambda s: None)
    sc = scenes.scene(name, accuracy=accuracy)
    assert sc.extrapolation == ("richardson" if accuracy < 1e-4 else "none")
    m = scenes.measure(sc)
    assert m["status"] == "complete"
    err = scenes.errors(name, m, ref)
    assert err["err_V"] <= accuracy


def test_accuracy_1e3_is_delivered_on_fig5_volumes():
    """A p-V curve asked 1e-3 (numerics.accuracy, the curves' error model): fig. 5's seven volumes at phi = 0.17,
    p = 1.47 within 1e-3 of their converged values (Richardson from 400/800 cells of the curves' grid,
    docs/numerics.md; measured 9.8e-4 at the 110 cells it picks)."""
    import numpy as np

    from dedae.analyses.scene import scene_from
    from dedae.io.config import load_config
    from dedae.static.equilibria import search_equilibria

    converged = np.array([1.469696, 2.191758, 3.896786, 3.930997, 4.025825, 4.169468, 288.368611])
    sc = scene_from(load_config(scenes.CONFIGS["S3"], [("numerics.accuracy", 1e-3)]))
    found = search_equilibria(sc.material.short_time(), sc.grid, sc.voltage.phi, 1.47)
    assert len(found.states) == 7
    assert np.max(np.abs(np.array([s["V"] for s in found.states]) / converged - 1.0)) <= 1e-3
