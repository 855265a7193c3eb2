"""numerics.accuracy delivers the error it promises (slow: a Richardson reference per scene)."""

import pytest

from dedae.bench import scenes
from dedae.bench.work_precision import reference


@pytest.mark.slow
@pytest.mark.parametrize("name", ["S1", "S2"])
def test_accuracy_1e3_is_delivered_in_V(name):
    ref = reference(name, ns=(100, 200, 400), rtol=1e-8, outdir=None, log=lambda s: None)
    m = scenes.measure(scenes.scene(name, accuracy=1e-3))
    assert m["status"] == "complete"
    err = scenes.errors(name, m, ref)
    assert err["err_V"] <= 1e-3
