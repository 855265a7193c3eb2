"""A run computes on one BLAS thread (analyses/blas.py) and leaves the process's setting as it found it."""

from __future__ import annotations

import numpy as np  # noqa: F401  (loads numpy's BLAS, so that threadpoolctl sees it)
import scipy.linalg  # noqa: F401
from threadpoolctl import threadpool_info

from dedae.analyses import run as run_module
from dedae.analyses.blas import one_blas_thread
from support import scene as make_scene


def _blas_threads():
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


def test_one_blas_thread_inside_and_restored_after():
    before = _blas_threads()
    assert before, "no BLAS library loaded: nothing to limit"
    with one_blas_thread():
        assert set(_blas_threads()) == {1}
    assert _blas_threads() == before


def test_run_scene_drives_the_analysis_on_one_blas_thread(monkeypatch):
    seen = []
    monkeypatch.setitem(run_module.DRIVERS, "transient", lambda scene, observer: seen.append(_blas_threads()))
    run_module.run_scene(make_scene({"numerics": {"cells": 10}}))
    assert seen == [[1] * len(_blas_threads())]
