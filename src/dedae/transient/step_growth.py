"""IDA's step-size growth (docs/numerics.md, "IDA's step-size growth"), set through the SUNDIALS C API.

After an accepted step IDA (SUNDIALS 7) grows its step, when it grows it, by doubling it (measured in
tests/unit/analyses/test_step_growth.py). On the approach to slack of the fig. 12 ramp
K = 0.5, Vc = 525 (80 cells, rtol 1e-6) that rule locked into a cycle at order one: a step accepted, the next
attempt failing its error test (its Newton iteration ended after one iteration on the previous Jacobian), the
step cut, a new Jacobian for the new step size, and never two steps alike, so that the order could not rise.
The solution itself is smooth there: BDF1 steps from a state at phi = 0.17397 with Newton converged to the end
have the local-error estimate 0.16, 0.64, 2.6 at steps 1e-5, 2e-5, 4e-5 (h^2, as it should), and the reduced
dynamics of the dashpots have rates of at most 70. Measured: 4,818 steps, 1,615 error-test failures, 3,792
Jacobians; 4,461 of the steps in phi 0.16-0.1795, 3,837 of them at order one with steps of 2e-6-8e-6. With
the step held unless it may grow by 1.2, and then grown by at most 1.3: 1,351 steps, 215 error-test failures,
1,049 Jacobians, the same slack state (phi 0.179482; converged 0.179426, from rtol 1e-7 with either rule) and
critical voltage (0.108597; 0.108598 before, reference 0.10859). The bounds are measured, not derived: a growth
of up to 1.5 took 1,282 steps here but moved the fold time of fig. 7b (40 cells) by 4.1e-5 from rtol 1e-6 to
1e-7 (IDA's own rule: 1.5e-5; this one: 7.3e-6); a growth of exactly 1.2 put it 1.5e-4 from the reference at
200 cells and rtol 1e-5 (IDA's rule: 7.0e-5; this one: 5.6e-5); holding below 1.3 took 2,077 steps here.

scikit-sundae 1.2 does not expose these two options. They are set on the solver's IDA memory, whose pointer is
the first field of scikit-sundae's compiled solver object (after the Python object header and the Cython method
table); that layout is checked (the package version, the class and its size) before anything is called, and
where it does not match the solver keeps IDA's defaults and the run says so (:func:`apply_step_growth`).
"""

from __future__ import annotations

import ctypes
import glob
import os
from dataclasses import dataclass
from functools import lru_cache


@dataclass(frozen=True)
class StepGrowth:
    """After an accepted step the step is held while the error estimate allows a growth below ``hold_below``,
    and grows by at most ``max_factor`` otherwise (IDA's own rule doubles it when it grows it: measured in
    tests/unit/analyses/test_step_growth.py)."""

    hold_below: float = 1.2
    max_factor: float = 1.3


#: the growth rule of every IDA segment: grow by 1.2-1.3 when the error estimate allows it, else hold (measured
#: on the approach to slack and on the fold time of fig. 7b: module docstring)
STEP_GROWTH = StepGrowth()

#: the compiled solver object this module knows the layout of: scikit-sundae's version prefix, the class and
#: its size in bytes (header 16, method table 8, nine pointers, the int NEQ padded to 8, four object fields)
_KNOWN_LAYOUT = ("1.2.", "sksundae._cy_ida", "IDA", 144)
MEM_OFFSET = 24  # the IDA memory pointer: right after the object header and the method table


@lru_cache(maxsize=1)
def ida_library():
    """The SUNDIALS IDA library scikit-sundae's extension was linked against (the wheel's bundled copy), or
    None when it cannot be found."""
    import sksundae

    here = os.path.dirname(sksundae.__file__)
    patterns = [os.path.join(here, "..", "scikit_sundae.libs", "libsundials_ida*"),
                os.path.join(here, ".dylibs", "libsundials_ida*"), os.path.join(here, "libsundials_ida*")]
    for pattern in patterns:
        for path in sorted(glob.glob(pattern)):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            lib.IDASetEtaFixedStepBounds.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double]
            lib.IDASetEtaMax.argtypes = [ctypes.c_void_p, ctypes.c_double]
            return lib
    return None


def ida_memory(solver) -> int | None:
    """The IDA memory pointer of an initialised scikit-sundae ``IDA`` solver, or None if its compiled object
    is not the layout this module knows (another scikit-sundae version) or the solver has no memory yet."""
    import sksundae

    inner = getattr(solver, "_IDA__IDA", None)  # the compiled solver the Python class wraps
    version, module, name, size = _KNOWN_LAYOUT
    cls = type(inner)
    if (inner is None or not sksundae.__version__.startswith(version) or cls.__module__ != module
            or cls.__name__ != name or cls.__basicsize__ != size):
        return None
    return ctypes.c_void_p.from_address(id(inner) + MEM_OFFSET).value or None


def apply_step_growth(solver, growth: StepGrowth = STEP_GROWTH) -> bool:
    """Set IDA's step-size growth on an initialised solver (after ``init_step``); False (IDA's defaults kept)
    when the solver's memory or the library cannot be reached safely."""
    mem = ida_memory(solver)
    lib = ida_library() if mem is not None else None
    if lib is None:
        return False
    ok = lib.IDASetEtaFixedStepBounds(ctypes.c_void_p(mem), 0.0, growth.hold_below) == 0
    return ok and lib.IDASetEtaMax(ctypes.c_void_p(mem), growth.max_factor) == 0
