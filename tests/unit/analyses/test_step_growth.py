"""IDA's step-size growth set through the SUNDIALS C API (dedae.transient.step_growth): the pointer is IDA's
memory, and the rule is in force (IDA's own rule doubles the step; dedae's grows it by at most 1.5)."""

import ctypes

import numpy as np
import pytest

from dedae.transient import step_growth as sg


def _relaxing(t, y, yp, res):
    """y0' = -50 (y0 - cos t), y1 = y0^2: a smooth index-1 DAE with a differential and an algebraic state."""
    res[0] = yp[0] + 50.0 * (y[0] - np.cos(t))
    res[1] = y[1] - y[0] ** 2


def _steps(rule: bool):
    import sksundae as sun

    solver = sun.ida.IDA(_relaxing, algebraic_idx=[1], rtol=1e-8, atol=1e-10)
    solver.init_step(0.0, np.array([1.0, 1.0]), np.zeros(2))
    assert not rule or sg.apply_step_growth(solver)
    t = [0.0]
    while t[-1] < 20.0:
        t.append(float(solver.step(20.0, method="onestep").t))
    return solver, np.diff(t)


def test_the_memory_pointer_is_the_solvers_ida_memory():
    """IDA's own step counter, read through the pointer, is the number of steps the solver returned."""
    solver, h = _steps(rule=False)
    mem = sg.ida_memory(solver)
    assert mem is not None
    count = ctypes.c_long()
    assert sg.ida_library().IDAGetNumSteps(ctypes.c_void_p(mem), ctypes.byref(count)) == 0
    assert count.value == len(h)


@pytest.mark.parametrize("rule,largest", [(False, 2.0), (True, sg.STEP_GROWTH.max_factor)])
def test_the_step_grows_by_the_rule_in_force(rule, largest):
    _, h = _steps(rule)
    growth = h[1:] / h[:-1]
    assert growth.max() == pytest.approx(largest, rel=1e-9)
    if rule:
        assert np.sum(growth > 1.0 + 1e-9) > 10  # it does grow, by less than IDA's doubling


def test_an_unknown_solver_object_keeps_idas_defaults():
    class NotASolver:
        pass

    assert sg.ida_memory(NotASolver()) is None
    assert sg.apply_step_growth(NotASolver()) is False


def test_a_run_says_when_its_segments_keep_idas_rule(monkeypatch):
    """The rule is set on every segment of a run; where it cannot be, the archive's info says so."""
    from dedae.io.config import load_config
    from dedae.studies.job import run_config
    from dedae.transient import segment

    cfg = load_config("fig09_constant_phi012_vc275", ["numerics.cells=10", "time.t_end=0.1", "time.outputs=3"])
    assert "ida_step_growth" not in run_config(cfg).info
    monkeypatch.setattr(segment, "apply_step_growth", lambda solver: False)
    assert run_config(cfg).info["ida_step_growth"].startswith("IDA's defaults")
