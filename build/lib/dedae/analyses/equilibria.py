"""``dedae equilibria``: every equilibrium at a pressure and voltage of the paper's material, as plain rows."""

from __future__ import annotations

from dedae.discrete.grid import Grid
from dedae.model.material import Material
from dedae.static.equilibria import equilibria_at

KEYS = ("V", "p", "phi", "pole_stretch", "convex", "morse_index", "stable")


def equilibria(phi: float, p: float, k: float = 1.0, jlim: float = 270.0, limit: str = "short",
               cells: int = 100) -> list[dict]:
    """Every equilibrium at pressure p and voltage phi (pressure control), sorted by V: V, p, phi,
    pole_stretch, convex, morse_index, stable."""
    mat = Material.paper(k, jlim)
    mat = mat.short_time() if limit == "short" else mat.long_time()
    rows = equilibria_at(mat, Grid.graded(int(cells)), float(phi), float(p))
    return [{key: (bool(r[key]) if key in ("convex", "stable") else (int(r[key]) if key == "morse_index"
                                                                     else float(r[key])))
             for key in KEYS} for r in rows]
