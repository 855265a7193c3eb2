"""``dedae equilibria``: every equilibrium at a pressure and voltage of the paper's material, as plain rows,
with what the search could not decide."""

from __future__ import annotations

from dataclasses import dataclass

from dedae.analyses.blas import one_blas_thread
from dedae.discrete.grid import STATIC_GRADING, Grid
from dedae.model.material import Material
from dedae.static.equilibria import search_equilibria

KEYS = ("V", "p", "phi", "pole_stretch", "convex", "morse_index", "stable")


@dataclass(frozen=True)
class EquilibriaAnswer:
    """The states (plain rows, sorted by V) and ``undecided``: '' when the list is complete, else which part
    of the state space the search could not resolve (the list may then miss states there)."""

    states: list
    undecided: str = ""


def search(phi: float, p: float, k: float = 1.0, jlim: float = 270.0, limit: str = "short",
           cells: int = 100, grading: float = STATIC_GRADING) -> EquilibriaAnswer:
    """Every equilibrium at pressure p and voltage phi (pressure control), sorted by V: V, p, phi,
    pole_stretch, convex, morse_index, stable; and the search's note on what it could not decide. The grid is
    graded with the p-V curves' pole refinement (docs/numerics.md, Grid)."""
    mat = Material.paper(k, jlim)
    mat = mat.short_time() if limit == "short" else mat.long_time()
    with one_blas_thread():
        found = search_equilibria(mat, Grid.graded(int(cells), float(grading)), float(phi), float(p))
    rows = [{key: (bool(r[key]) if key in ("convex", "stable") else (int(r[key]) if key == "morse_index"
                                                                     else float(r[key])))
             for key in KEYS} for r in found.states]
    return EquilibriaAnswer(rows, found.undecided)


def equilibria(phi: float, p: float, k: float = 1.0, jlim: float = 270.0, limit: str = "short",
               cells: int = 100, grading: float = STATIC_GRADING) -> list[dict]:
    """The states of :func:`search` (sorted by V), without its note."""
    return search(phi, p, k, jlim, limit, cells, grading).states
