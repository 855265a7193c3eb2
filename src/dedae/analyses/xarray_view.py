"""A Result as an :class:`xarray.Dataset` (the optional ``xarray`` extra): labelled arrays over a strictly
increasing independent variable, so that ``.interp`` and ``.sel`` work (docs/archive.md describes the fields).
"""

from __future__ import annotations

import json

import numpy as np

from dedae.analyses.result import AXES, BRANCH_FIELDS, CELL_FIELDS, NODE_FIELDS, SCALAR_META

#: meaning of the curve variables (an equilibrium curve, one entry per point)
CURVE_META = {
    "V": "balloon volume V/R^3", "p": "gauge pressure pR/(mu H)", "phi": "voltage Phi/(H sqrt(mu/eps))",
    "pole_stretch": "stretch at the pole", "morse_index": "negative eigenvalues of the pressure-controlled Hessian",
    "convex": "meridian profile concave-down everywhere", "stable": "Hessian of G positive definite",
    "slack": "some meridional stress sigma1 <= 0",
}


def strict_axis(values) -> tuple[np.ndarray, np.ndarray] | None:
    """(coordinate, jump flag) of a non-decreasing axis: a value repeated by the states of one instant moves one
    floating-point step up per repeat (``numpy.nextafter``), flagged "before" (the first) and "after" (the
    others); None when the axis ever decreases (a quasi-static path under a falling table program)."""
    v = np.asarray(values, dtype=float).copy()
    if len(v) and (np.any(np.diff(v) < 0) or not np.all(np.isfinite(v))):
        return None
    jump = np.full(len(v), "", dtype=object)
    repeats = np.flatnonzero(np.diff(v) == 0) + 1  # a few: jumps and the switch-on, never one per output
    for i in repeats:
        v[i] = np.nextafter(v[i - 1], np.inf)
        jump[i] = "after"
        if jump[i - 1] == "":
            jump[i - 1] = "before"
    return v, jump.astype(str)


def result_dataset(r):
    """The :meth:`dedae.analyses.result.Result.to_xarray` Dataset of ``r``."""
    import xarray as xr

    axis = r.axis
    strict = strict_axis(r.t)
    n = len(r.t)
    dim = axis if strict is not None else "sample"  # a decreasing path keeps its order; no index over it
    coords = {"sample": (dim, np.arange(n), {"description": "index of the state in the archive"}),
              "X": ("X", np.asarray(r.X, float), {"description": "Lagrangian coordinate of the nodes (0: pole)",
                                                  "units": "1"}),
              "X_mid": ("X_mid", np.asarray(r.X_mid, float), {"description": "Lagrangian coordinate of the "
                                                                              "cell midpoints", "units": "1"})}
    axis_attrs = {"description": AXES[axis], "units": "1"}
    if strict is not None:
        coords[axis] = (dim, strict[0], axis_attrs)
        coords["jump"] = (dim, strict[1], {"description": "'before' / 'after': the two states of one instant "
                                                          "(a jump, the switch-on); '' elsewhere"})
    else:
        coords[axis] = (dim, np.asarray(r.t, float), axis_attrs)
    data = {}
    for name, v in (r.scalars or {}).items():
        if name == axis:  # the coordinate itself
            continue
        data[name] = ((dim,), np.asarray(v, float), {"description": SCALAR_META.get(name, name), "units": "1"})
    for group, meta, dims in ((r.nodes, NODE_FIELDS, (dim, "X")), (r.cells, CELL_FIELDS, (dim, "X_mid")),
                              (r.branches, BRANCH_FIELDS, (dim, "branch", "X_mid"))):
        for name, v in (group or {}).items():
            data[name] = (dims, np.asarray(v, float), {"description": meta.get(name, name), "units": "1"})
    if r.branches:
        nb = np.asarray(next(iter(r.branches.values()))).shape[1]
        coords["branch"] = ("branch", np.arange(nb), {"description": "index of the Maxwell branch"})
    if r.curve is not None:
        for name, meta in CURVE_META.items():
            data[f"curve_{name}"] = (("point",), np.asarray(getattr(r.curve, name)),
                                     {"description": "equilibrium curve: " + meta})
    attrs = {"name": r.name, "analysis": r.analysis, "status": r.status, "axis": axis,
             "events": json.dumps([e.as_dict() for e in r.events], default=float),
             "critical": json.dumps(r.critical, default=float)}
    if r.config is not None:
        attrs["config_yaml"] = str(getattr(r.config, "yaml", ""))
    return xr.Dataset(data, coords=coords, attrs=attrs)
