"""The equilibrium problem at frozen dashpots: the total potential G, its exact gradient and Hessian blocks.

At frozen xi the shape is a stationary point of G(q) = F(q) + Pi(V(q)) (docs/model.md: the membrane energy
with the battery, plus the gas potential whose V-derivative is -p). Its Hessian is K + gamma u u^T with
K = Hess F - p Hess V, u = dV/dq and gamma = -dp/dV (0 under pressure control): the equilibrium is stable when
that matrix is positive definite (:mod:`dedae.static.stability`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dedae.discrete.bordered import BorderedBand, solve_bordered
from dedae.discrete.membrane import CellTerms, Membrane
from dedae.model.material import InadmissibleState


@dataclass(frozen=True)
class Terms:
    """Everything the solvers need at one state, all exact.

    ``gradient`` grad G (n,); ``stiffness`` the local blocks of K = Hess F - p Hess V, (cells, 4, 4), or None
    when only the gradient was asked for; ``volume_gradient`` u = dV/dq; ``gas_stiffness`` gamma = -dp/dV;
    ``pressure`` p and ``volume`` V of the state; ``cells`` the per-cell pieces they were built from."""

    gradient: np.ndarray
    stiffness: np.ndarray | None
    volume_gradient: np.ndarray
    gas_stiffness: float
    pressure: float
    volume: float
    cells: CellTerms


@dataclass
class EquilibriumProblem:
    """The equilibrium problem at frozen dashpot log-stretches (zeta1, zeta2), voltage phi and a gas."""

    membrane: Membrane
    gas: object  # FixedAir or Pressure
    phi: float = 0.0
    zeta1: np.ndarray | None = None
    zeta2: np.ndarray | None = None

    def potential(self, q) -> float:
        """G = F + Pi(V); +inf outside the admissible set (so descent never leaves it)."""
        mem = self.membrane
        kin = mem.kinematics(q)
        if np.any(kin.l2 <= 0) or np.any(kin.l1 <= 0):
            return np.inf
        F = mem.energy(q, self.zeta1, self.zeta2, self.phi)
        return self._total(F, mem.volume(q))

    def potential_of(self, cells: CellTerms) -> float:
        """G from cell terms already evaluated at the state (no second evaluation)."""
        return self._total(float(np.sum(self.membrane.weight * cells.resp.W)), cells.volume)

    def _total(self, F: float, V: float) -> float:
        if not np.isfinite(F):
            return np.inf
        if getattr(self.gas, "chamber_volume", None) is not None and V + self.gas.chamber_volume <= 0:
            return np.inf
        return F + self.gas.potential(V)

    def terms(self, q, hessian: bool = True) -> Terms:
        """Gradient of G, the local blocks of K, u = dV/dq, gamma, p, V at q (all exact)."""
        mem = self.membrane
        ct = mem.cell_terms(q, self.zeta1, self.zeta2, self.phi, hessian=hessian)
        if np.any(~np.isfinite(ct.grad)):
            raise InadmissibleState("Gent lock or non-positive stretch")
        V = ct.volume
        p = float(self.gas.pressure(V))
        u = mem.assemble_vector(ct.vgrad)
        g = mem.assemble_vector(ct.grad) - p * u
        K = None if not hessian else ct.hess - p * ct.vhess
        return Terms(g, K, u, self.gas.stiffness(V), p, V, ct)

    def scaled_residual(self, g) -> float:
        """max |g_i / m_i|: out-of-balance force per reference area (a stress)."""
        return float(np.max(np.abs(g / self.membrane.mass)))

    def balanced(self, g, cells: CellTerms, tol: float) -> bool:
        """Force balance to ``tol`` relative to the stress level: the gradient's roundoff grows with the
        stresses (the Gent-stiffened branch carries sigma ~ 500), so an absolute test cannot be met there."""
        return self.scaled_residual(g) < tol * max(1.0, float(np.max(np.abs(cells.resp.S))))

    def bordered(self, terms: Terms, last_row=None, corner: float = 1.0,
                 gas_stiffness: float | None = None) -> BorderedBand:
        """[[K, -u], [gamma u^T, 1]]: the Newton matrix with the pressure as an extra unknown (nonsingular exactly
        when K + gamma u u^T is), K banded. ``last_row``/``corner`` replace the gas row, as a constraint (arclength,
        volume or pole control) does; ``gas_stiffness`` overrides gamma."""
        gamma = terms.gas_stiffness if gas_stiffness is None else gas_stiffness
        border = gamma * terms.volume_gradient if last_row is None else last_row
        return self.membrane.bordered_band(terms.stiffness, -terms.volume_gradient, border, corner)

    def solve_bordered(self, terms: Terms, rhs, last_row=None, corner: float = 1.0,
                       gas_stiffness: float | None = None) -> np.ndarray:
        """The solution of :meth:`bordered`'s matrix for ``rhs`` (dedae.discrete.bordered.solve_bordered: block
        elimination on the banded K, a sparse LU of the whole where that fails; NaNs where it is singular)."""
        return solve_bordered(self.bordered(terms, last_row, corner, gas_stiffness), rhs)

    def at(self, phi: float | None = None, gas=None) -> "EquilibriumProblem":
        """The same membrane and dashpot state at another voltage and/or gas."""
        return EquilibriumProblem(self.membrane, self.gas if gas is None else gas,
                                  self.phi if phi is None else phi, self.zeta1, self.zeta2)
