"""Extrema of a scalar function of one parameter: a scan, then Brent's bounded search in each bracket.

Used for the pressure folds of p-V curves (a maximum or minimum of p along a parametrisation that is smooth
through them: prescribed volume or pole stretch), by the benches and the shooting cross-check alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

from scipy.optimize import minimize_scalar


@dataclass(frozen=True)
class Extremum:
    """A local extremum of f: where (x), its value, and whether it is a maximum."""

    x: float
    value: float
    maximum: bool


def local_extrema(values: Sequence[float]) -> list[tuple[int, bool]]:
    """Indices i of the sampled values that are local extrema (ties count), each with True for a maximum."""
    out = []
    for i in range(1, len(values) - 1):
        peak = values[i] >= values[i - 1] and values[i] >= values[i + 1]
        valley = values[i] <= values[i - 1] and values[i] <= values[i + 1]
        if peak or valley:
            out.append((i, bool(peak)))
    return out


def refine(f: Callable[[float], float], lo: float, hi: float, maximum: bool, xatol: float) -> Extremum:
    """Brent's bounded search for the extremum of f in [lo, hi]."""
    sgn = -1.0 if maximum else 1.0
    r = minimize_scalar(lambda x: sgn * f(float(x)), bounds=(lo, hi), method="bounded", options={"xatol": xatol})
    return Extremum(float(r.x), sgn * float(r.fun), maximum)


def scan_extrema(f: Callable[[float], float], scan: Sequence[float], count: int | None = None,
                 xatol: float = 1e-5) -> list[Extremum]:
    """The first ``count`` local extrema of f (all if None): f on the scan, then :func:`refine` between the
    neighbours of every sampled extremum."""
    values = [f(float(x)) for x in scan]
    out = []
    for i, maximum in local_extrema(values):
        out.append(refine(f, scan[i - 1], scan[i + 1], maximum, xatol))
        if count is not None and len(out) == count:
            break
    return out
