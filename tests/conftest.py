"""Shared fixtures. The helper modules beside this file (support, _io_synthetic) are importable from every test
folder: the unit tests mirror the packages (unit/<stage>/), the scenario suites (paper, hard cases, faults,
fuzzing) live in scenarios/."""

import os
import sys

import pytest
from hypothesis import settings

# CI runs the fuzzers on a fixed sequence of examples (a red CI then means a change broke something, not a new
# random draw); a developer's `make test` draws new examples every run and keeps exploring
settings.register_profile("ci", derandomize=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from support import paper_material  # noqa: E402
from dedae.discrete.grid import Grid  # noqa: E402


@pytest.fixture
def graded16():
    """The graded grid of 16 cells most unit tests run on."""
    return Grid.graded(16)


@pytest.fixture
def paper():
    """The paper's viscoelastic material: k = 0.5, Jlim = 270, one Maxwell branch."""
    return paper_material()


@pytest.fixture
def fake_solver(monkeypatch):
    """The CLI and job plumbing without the solvers: runs and equilibria answered by a FakeSolver."""
    from _io_synthetic import FakeSolver
    from dedae.analyses import equilibria
    from dedae.studies import job

    fake = FakeSolver()
    monkeypatch.setattr(job, "run_config", fake.run)
    monkeypatch.setattr(equilibria, "equilibria", fake.equilibria)
    monkeypatch.setattr(equilibria, "search", fake.search)
    return fake
