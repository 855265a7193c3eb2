"""The Lagrangian grid in X (pole X = 0, clamp X = 1) and the layout of the shape unknowns.

Shape unknowns q = [z_0, x_1, z_1, ..., x_{N-1}, z_{N-1}]: the pole height z_0 is free, x_0 = 0,
x_N = 1 and z_N = 0 are the clamp and axis conditions (docs/numerics.md). Node i owns x_i at
2i - 1 and z_i at 2i, so a cell couples unknowns at most three places apart (half bandwidth 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: pole refinement g of the graded grid for runs in time (analysis: transient, quasistatic): on the fig. 9 scene
#: S1 its error in V(t) is 2.35/N^2 against 3.24/N^2 at g = 3 (docs/numerics.md, Grid)
GRADING = 1.5
#: pole refinement g of the graded grid for p-V curves and their equilibria (analysis: curve, dedae equilibria):
#: the localised pole states of fig. 5 (pole stretch 9 within X < 0.01) converge with a 4.7 times smaller
#: constant than at g = 1.5, and the phi = 0.17 fold list is the same at 100, 200 and 400 cells
#: (docs/numerics.md, Grid)
STATIC_GRADING = 3.0


@dataclass(frozen=True)
class Grid:
    nodes: np.ndarray  # X_0 = 0 < ... < X_N = 1
    #: the map's pole refinement g (0: uniform) when the nodes are X(s) of uniform s; None for nodes by hand
    grading: float | None = None

    @classmethod
    def uniform(cls, cells: int) -> "Grid":
        return cls(np.linspace(0.0, 1.0, cells + 1), 0.0)

    def refined(self, factor: int) -> "Grid":
        """``factor`` times the cells on the same map: every node of this grid is a node of the refined one, and
        the error expansion in h = 1/N is the same (Richardson's extrapolation, docs/numerics.md)."""
        if self.grading is None:
            raise ValueError("a grid of nodes given by hand has no map to refine")
        return Grid.graded(self.cells * int(factor), self.grading)

    @classmethod
    def graded(cls, cells: int, grading: float = GRADING) -> "Grid":
        """Cells grow geometrically-smoothly from pole to clamp, edge/pole size ratio exp(grading):
        X(s) = (exp(g s) - 1) / (exp(g) - 1). A smooth map keeps the scheme second order."""
        s = np.linspace(0.0, 1.0, cells + 1)
        if grading <= 1e-12:
            return cls(s, 0.0)
        X = np.expm1(grading * s) / np.expm1(grading)
        X[0], X[-1] = 0.0, 1.0
        return cls(X, float(grading))

    @property
    def cells(self) -> int:
        return len(self.nodes) - 1

    @property
    def n_unknowns(self) -> int:
        return 2 * self.cells - 1

    @property
    def dX(self) -> np.ndarray:
        return np.diff(self.nodes)

    @property
    def X_mid(self) -> np.ndarray:
        return 0.5 * (self.nodes[1:] + self.nodes[:-1])

    @property
    def X_sum(self) -> np.ndarray:
        """X_j + X_{j+1}: the hoop stretch of a cell is (x_j + x_{j+1}) / (X_j + X_{j+1})."""
        return self.nodes[1:] + self.nodes[:-1]

    @property
    def cell_weight(self) -> np.ndarray:
        """2 pi X_mid dX: the reference volume (per unit thickness) of each cell."""
        return 2.0 * np.pi * self.X_mid * self.dX

    @property
    def node_mass(self) -> np.ndarray:
        """Lumped reference area per unknown (half of each adjacent cell); the metric of the indicator."""
        w = self.cell_weight
        m_node = np.zeros(self.cells + 1)
        m_node[:-1] += 0.5 * w
        m_node[1:] += 0.5 * w
        m = np.empty(self.n_unknowns)
        m[0] = m_node[0]
        m[1::2] = m_node[1:-1]
        m[2::2] = m_node[1:-1]
        return m

    def cell_dofs(self) -> np.ndarray:
        """(cells, 4) global indices of (x_j, z_j, x_{j+1}, z_{j+1}); -1 where the value is fixed."""
        N = self.cells
        j = np.arange(N)
        idx = np.stack([2 * j - 1, 2 * j, 2 * j + 1, 2 * j + 2], axis=1)
        idx[idx >= self.n_unknowns] = -1
        idx[0, 0] = -1  # x_0 = 0
        return idx

    def split(self, q: np.ndarray):
        """Node coordinates (x, z), each of length N + 1, from the shape unknowns."""
        N = self.cells
        x = np.empty(N + 1)
        z = np.empty(N + 1)
        x[0], x[N] = 0.0, 1.0
        z[N] = 0.0
        z[0] = q[0]
        x[1:N] = q[1::2]
        z[1:N] = q[2::2]
        return x, z

    def join(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        q = np.empty(self.n_unknowns)
        q[0] = z[0]
        q[1::2] = x[1:-1]
        q[2::2] = z[1:-1]
        return q

    def cap(self, height: float) -> np.ndarray:
        """Spherical cap of pole height ``height`` with uniform meridional stretch: the inflation's first guess."""
        X = self.nodes
        if height <= 0:
            return self.join(X.copy(), np.zeros_like(X))
        radius = (1.0 + height * height) / (2.0 * height)
        angle = np.arcsin(min(1.0, 1.0 / radius))
        if height > 1.0:
            angle = np.pi - angle
        theta = angle * X
        x = radius * np.sin(theta)
        z = radius * np.cos(theta) - radius * np.cos(angle)
        x[-1], z[-1] = 1.0, 0.0
        return self.join(x, z)
