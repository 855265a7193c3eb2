"""numerics.accuracy delivers the error it promises (slow: a Richardson reference per scene)."""

import pytest

from dedae import bench


@pytest.mark.slow
@pytest.mark.parametrize("name", ["S1", "S2"])
def test_accuracy_1e3_is_delivered_in_V(name):
    ref = bench.reference(name, ns=(100, 200, 400), rtol=1e-8, outdir=None, log=lambda s: None)
    m = bench.measure(bench.scene(name, accuracy=1e-3))
    assert m["status"] == "complete"
    err = bench.errors(name, m, ref)
    assert err["err_V"] <= 1e-3
