"""The viscoelastic balloon as one index-1 DAE for IDA (docs/numerics.md).

State y = [q (shape, algebraic), zeta1, zeta2 (dashpot log-stretches per branch and cell, differential),
p (pressure, algebraic; only under fixed air)]. Residual:

    grad F(q, zeta, phi(t)) - p grad V(q) = 0               force balance (discrete paper 2.5, 2.6)
    zeta' - r(q, zeta) = 0                                   dashpots (paper 2.12-2.14, log form)
    p - p_gas(V(q)) = 0                                      gas law (paper 2.19)   [fixed air]

Under pressure control p = p(t) is not a state (only what the scene needs). The Jacobian is analytic and
sparse: a banded shape block, the dashpot blocks next to it and one pressure row and column (O(N) nonzeros),
delivered to SUNDIALS' sparse solver in CSC order through a precomputed scatter map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit

from dedae.discrete.bordered import BorderedBand
from dedae.discrete.membrane import Membrane, force_kernel
from dedae.discrete.sparse import csc_scatter
from dedae.model.loading import FixedAir, VoltageProgram
from dedae.model.material import dashpot_rate, dashpot_rates


#: the length against which IDA measures the error of a node coordinate: the clamp radius (the length unit)
POSITION_SCALE = 1.0

#: Systems up to this many states (80 cells of one branch under fixed air) are solved dense by IDA under
#: ``numerics.linear_solver: auto``, larger ones sparse. Which is faster at small N depends on the load (S1 at
#: rtol 1e-6, fastest of 3, timed by hand): quiet, sparse 0.19 s against dense 0.26 s at 50 cells and 0.27
#: against 0.41 s at 80; beside one busy process on the 2 cores dense 0.22 against 0.36 s at 50 and 0.33
#: against 0.39 s at 80, sparse ahead from 100 either way (0.31 against 0.42 s): dense up to here is the choice
#: that is not the slower under load (README, Speed)
DENSE_MAX_STATES = 330


@dataclass(frozen=True)
class Layout:
    n_shape: int
    n_branches: int
    n_cells: int
    has_pressure: bool

    @property
    def n_zeta(self) -> int:
        return self.n_branches * self.n_cells

    @property
    def size(self) -> int:
        return self.n_shape + 2 * self.n_zeta + (1 if self.has_pressure else 0)

    @property
    def zeta1(self) -> slice:
        return slice(self.n_shape, self.n_shape + self.n_zeta)

    @property
    def zeta2(self) -> slice:
        return slice(self.n_shape + self.n_zeta, self.n_shape + 2 * self.n_zeta)

    @property
    def ip(self) -> int:
        return self.size - 1

    @property
    def algebraic(self) -> np.ndarray:
        idx = list(range(self.n_shape))
        if self.has_pressure:
            idx.append(self.ip)
        return np.array(idx, dtype=int)


@njit(cache=True)
def _jacobian_kernel(hess, vhess, p, valid, dl1, dl2, l1, l2, w, h11, h12, h22, c, cj, tail, positions, data):
    """data[positions[k]] += value of triplet k, in the order _build_pattern lists them: the shape block
    K = Hess F - p Hess V; d(grad_u)/d zeta_b1 = -w (h11 de1/du + h12 de2/du), d/d zeta_b2 = -w (h12 de1/du +
    h22 de2/du); the dashpot rows' d r/d u (with a minus: the residual is zeta' - r); the zeta-zeta 2x2 blocks
    cj + d(-r)/d zeta (r depends on zeta through e = ln l - zeta); then ``tail`` (the pressure row and column)."""
    nc = hess.shape[0]
    nb = h11.shape[0]
    k = 0
    for j in range(nc):
        for a in range(4):
            if valid[j, a]:
                for b in range(4):
                    if valid[j, b]:
                        data[positions[k]] += hess[j, a, b] - p * vhess[j, a, b]
                        k += 1
    for block in range(4):  # dz1, dz2 (q rows), then -dr1, -dr2 (zeta rows), each over (branch, cell, local dof)
        for br in range(nb):
            cb = c[br]
            for j in range(nc):
                A11, A12, A22 = h11[br, j], h12[br, j], h22[br, j]
                if block == 0:
                    f1, f2 = -w[j] * A11, -w[j] * A12
                elif block == 1:
                    f1, f2 = -w[j] * A12, -w[j] * A22
                elif block == 2:
                    f1, f2 = -cb * (A11 - 0.5 * A12), -cb * (A12 - 0.5 * A22)
                else:
                    f1, f2 = -cb * (A12 - 0.5 * A11), -cb * (A22 - 0.5 * A12)
                for a in range(4):
                    if valid[j, a]:
                        data[positions[k]] += f1 * dl1[j, a] / l1[j] + f2 * dl2[j, a] / l2[j]
                        k += 1
    for block in range(4):  # (cj + A1), B1, A2, (cj + B2) over (branch, cell)
        for br in range(nb):
            cb = c[br]
            for j in range(nc):
                A11, A12, A22 = h11[br, j], h12[br, j], h22[br, j]
                if block == 0:
                    v = cj + cb * (A11 - 0.5 * A12)
                elif block == 1:
                    v = cb * (A12 - 0.5 * A22)
                elif block == 2:
                    v = cb * (A12 - 0.5 * A11)
                else:
                    v = cj + cb * (A22 - 0.5 * A12)
                data[positions[k]] += v
                k += 1
    for i in range(tail.size):
        data[positions[k]] += tail[i]
        k += 1


@njit(cache=True)
def _residual_kernel(q, z1, z2, yp, phi, p, dX, X_sum, weight, dofs, k, jlim, shares, jlims, nodes, cells, point,
                     branch, dl1, dl2, grad, vgrad, no_blocks, force, viscosity, n_shape, n_zeta, res):
    """The DAE residual's force and dashpot rows (BalloonDAE.residual) in one pass: grad F - p grad V
    (discrete.membrane.force_kernel) and zeta' - r per branch and cell (model.material.dashpot_rate). Returns the
    enclosed volume, for the gas law's row."""
    V = force_kernel(q, z1, z2, phi, p, dX, X_sum, weight, dofs, k, jlim, shares, jlims, nodes, cells, point,
                     branch, dl1, dl2, grad, vgrad, no_blocks, force)
    for i in range(n_shape):  # a loop: a slice assignment costs seconds of compilation
        res[i] = force[i]
    nb, nc = z1.shape
    for b in range(nb):
        for j in range(nc):
            s1 = branch[0, b, j]
            s2 = branch[1, b, j]
            i = n_shape + b * nc + j
            res[i] = yp[i] - dashpot_rate(s1, s2, viscosity[b])
            res[i + n_zeta] = yp[i + n_zeta] - dashpot_rate(s2, s1, viscosity[b])
    return V


def _residual_work(membrane: Membrane) -> tuple:
    """The residual kernel's fixed arguments and work arrays from the grid to the force vector, in
    force_kernel's order (allocated once per DAE: IDA calls the residual at every Newton iteration)."""
    N = membrane.grid.cells
    mat = membrane.material
    shares, jlims = mat.branch_arrays()
    return (membrane.dX, membrane.X_sum, membrane.weight, np.ascontiguousarray(membrane.dofs), float(mat.k),
            float(mat.jlim), shares, jlims, np.empty((2, N + 1)), np.empty((5, N)), np.empty((4, N)),
            np.empty((2, mat.n_branches, N)), np.empty((N, 4)), np.empty((N, 4)), np.empty((N, 4)), np.empty((N, 4)),
            np.empty((0, 4, 4)), np.empty(membrane.n))


@dataclass(frozen=True)
class DashpotPush:
    """The algebraic rows' sensitivity at one state (:meth:`BalloonDAE.dashpot_push`): ``stiffness`` E_a (the
    Jacobian's algebraic rows and columns at cj = 0), ``push`` E_zeta r + E_t (how the dashpots' rates and the
    voltage's ramp move the balance), ``rates`` r (zeta1 then zeta2, the differential states' order)."""

    stiffness: sp.csc_matrix | BorderedBand  # the form asked for (dashpot_push)
    push: np.ndarray
    rates: np.ndarray


@dataclass(frozen=True)
class _PushMaps:
    """E_a's entries (``k_aa`` among the Jacobian's CSC values; ``csc_order``, ``csc_indices``, ``csc_indptr`` as
    its own CSC matrix) and E_zeta's (``k_ad`` at local rows
    ``row_ad`` and dashpot columns ``col_ad``), with a work array for the values."""

    n_a: int
    n_shape: int
    k_aa: np.ndarray
    k_ad: np.ndarray
    row_ad: np.ndarray
    col_ad: np.ndarray
    csc_order: np.ndarray
    csc_indices: np.ndarray
    csc_indptr: np.ndarray
    data: np.ndarray
    #: the banded form: the upper triangle of E_a's shape-shape block (``k_band`` among the values) at ``flat_band``
    #: in symmetric band storage of half bandwidth ``half_band`` (n_shape columns), the rest (pressure row and
    #: column) at ``k_border`` in the dense (n_a, n_a) ``flat_border`` (its shape-shape block unused)
    half_band: int
    k_band: np.ndarray
    flat_band: np.ndarray
    k_border: np.ndarray
    flat_border: np.ndarray


class BalloonDAE:
    """Residual, Jacobian and consistent derivatives of the balloon DAE for one scene."""

    def __init__(self, membrane: Membrane, gas, voltage: VoltageProgram):
        if membrane.material.n_branches == 0:
            raise ValueError("a hyperelastic membrane has no differential states: use the quasi-static path")
        self.membrane = membrane
        self.gas = gas
        self.voltage = voltage
        self.fixed_air = isinstance(gas, FixedAir)
        mat = membrane.material
        self.layout = Layout(membrane.n, mat.n_branches, membrane.grid.cells, self.fixed_air)
        self._viscosity = np.array([b.viscosity for b in mat.branches], dtype=float)
        self._rate_factor = 1.0 / (3.0 * self._viscosity)  # d rate / d stress (model.material.dashpot_rate)
        self._build_pattern()
        self._work = _residual_work(membrane)
        self._dense_index = None  # flat positions of the CSC values in a dense array (jacobian_dense)
        self._push_maps_cache = None  # dashpot_push's index maps into the CSC values (_push_maps)

    @property
    def small(self) -> bool:
        """Whether IDA's dense linear solver is the cheaper (DENSE_MAX_STATES): its choice under ``auto``."""
        return self.layout.size <= DENSE_MAX_STATES

    # ------------------------------------------------------------------ state helpers
    def split(self, y):
        L = self.layout
        q = y[: L.n_shape]
        z1 = y[L.zeta1].reshape(L.n_branches, L.n_cells)
        z2 = y[L.zeta2].reshape(L.n_branches, L.n_cells)
        return q, z1, z2

    def absolute_tolerances(self, rtol: float, atol: float) -> np.ndarray:
        """IDA's absolute tolerance per state: ``atol`` for the dashpot log-stretches and the pressure, and at least
        ``rtol`` times the clamp radius (the length unit, R = 1) for the node coordinates.

        A position's error is measured against the balloon's size, not against its own coordinate: near the clamp
        z -> 0, so a relative test asks there for ``atol`` absolute. Where the meridional tension is small the shape
        is very sensitive to the dashpots (dq/dzeta ~ 1/sigma1), tolerance-level errors of zeta show in those z as
        errors far above ``atol``, and IDA stalls at order one with tiny steps (the approach to slack of the fig. 12
        ramp K = 0.5, Vc = 525: 10,795 steps with atol on the coordinates, 4,755 with this floor)."""
        tol = np.full(self.layout.size, float(atol))
        tol[: self.layout.n_shape] = max(float(atol), float(rtol) * POSITION_SCALE)
        return tol

    def pressure_of(self, t, y) -> float:
        return float(y[self.layout.ip]) if self.fixed_air else float(self.gas.value)

    def pack(self, q, z1, z2, p=None) -> np.ndarray:
        y = np.concatenate([q, np.ravel(z1), np.ravel(z2)])
        if self.fixed_air:
            y = np.concatenate([y, [p if p is not None else float(self.gas.pressure(self.membrane.volume(q)))]])
        return y

    # ------------------------------------------------------------------ residual
    def _evaluate(self, t, y, hessian: bool):
        """Cell terms (energy and volume pieces) and pressure at (t, y): shared by residual and Jacobian."""
        q, z1, z2 = self.split(y)
        ct = self.membrane.cell_terms(q, z1, z2, self.voltage(t), hessian=hessian)
        return ct, self.pressure_of(t, y)

    def residual(self, t, y, yp, res):
        """F(t, y, y') into ``res``: the force rows grad F - p grad V, the dashpots' rows zeta' - r (paper
        2.12-2.14) and, at fixed air, the gas law (2.19), in one compiled pass (:func:`_residual_kernel`) over
        work arrays allocated once: IDA calls this at every Newton iteration."""
        L = self.layout
        p = float(y[L.ip]) if self.fixed_air else float(self.gas.value)
        V = _residual_kernel(y[: L.n_shape], y[L.zeta1].reshape(L.n_branches, L.n_cells),
                             y[L.zeta2].reshape(L.n_branches, L.n_cells), yp, float(self.voltage(t)), p, *self._work,
                             self._viscosity, L.n_shape, L.n_branches * L.n_cells, res)
        if self.fixed_air:
            res[L.ip] = p - float(self.gas.pressure(V))

    # ------------------------------------------------------------------ Jacobian
    def _build_pattern(self):
        L = self.layout
        mem = self.membrane
        nb, nc = L.n_branches, L.n_cells
        dofs = mem.dofs  # (nc, 4)
        z1_idx = L.n_shape + np.arange(nb * nc).reshape(nb, nc)
        z2_idx = z1_idx + L.n_zeta
        valid = mem.valid
        rows, cols = [mem.h_rows], [mem.h_cols]
        # q rows, zeta columns and zeta rows, q columns: (nb, nc, 4) each, masked by valid dofs
        vmask = np.broadcast_to(valid, (nb, nc, 4))
        qd = np.broadcast_to(dofs, (nb, nc, 4))
        for zidx in (z1_idx, z2_idx):
            zc = np.broadcast_to(zidx[:, :, None], (nb, nc, 4))
            rows.append(qd[vmask])
            cols.append(zc[vmask])
        for zidx in (z1_idx, z2_idx):
            zc = np.broadcast_to(zidx[:, :, None], (nb, nc, 4))
            rows.append(zc[vmask])
            cols.append(qd[vmask])
        # zeta-zeta 2x2 per branch and cell
        for a in (z1_idx, z2_idx):
            for b in (z1_idx, z2_idx):
                rows.append(a.ravel())
                cols.append(b.ravel())
        if L.has_pressure:
            n = L.n_shape
            rows += [np.arange(n), np.full(n, L.ip), [L.ip]]
            cols += [np.full(n, L.ip), np.arange(n), [L.ip]]
        rows = np.concatenate(rows).astype(np.int64)
        cols = np.concatenate(cols).astype(np.int64)
        N = L.size
        pattern, self._map, _ = csc_scatter(rows, cols, (N, N))  # triplet k -> position in the CSC data
        self.sparsity = pattern
        self._rows, self._cols = rows, cols
        # (row, column) of each CSC value: the index maps of jacobian_dense and dashpot_push are built from these
        self._csc_rows = pattern.indices.astype(np.int64)
        self._csc_cols = np.repeat(np.arange(N, dtype=np.int64), np.diff(pattern.indptr))
        self.nnz = pattern.nnz
        # lower/upper bandwidth if the state were handed to a band solver (pressure row makes it full)
        self.lband = int(np.max(rows - cols))
        self.uband = int(np.max(cols - rows))

    def jacobian_values(self, t, y, cj):
        """Triplet values of dF/dy + cj dF/dyp in the order of the pattern's triplets."""
        out = np.zeros(len(self._rows))
        self._fill(t, y, cj, out, np.arange(len(self._rows)))
        return out

    def _fill(self, t, y, cj, data, positions, evaluated=None):
        """Add the Jacobian's triplet values into data[positions[k]] (one compiled pass, in the pattern's order);
        ``evaluated``: the cell terms with their Hessians and the pressure at (t, y), when the caller has them."""
        L = self.layout
        mem = self.membrane
        ct, p = self._evaluate(t, y, hessian=True) if evaluated is None else evaluated
        h11, h12, h22 = ct.resp.branch_h  # (nb, nc)
        if L.has_pressure:
            u = mem.assemble_vector(ct.vgrad)
            tail = np.concatenate([-u, self.gas.stiffness(ct.volume) * u, [1.0]])
        else:
            tail = np.empty(0)
        _jacobian_kernel(ct.hess, ct.vhess, p, mem.valid, ct.dl1, ct.dl2, ct.kin.l1, ct.kin.l2, mem.weight,
                         h11, h12, h22, self._rate_factor, float(cj), tail, positions, data)

    def jacobian_csc(self, t, y, cj, out=None):
        """The Jacobian's CSC data (the pattern of ``sparsity``), into ``out`` when given."""
        data = np.zeros(self.nnz) if out is None else out
        if out is not None:
            data[:] = 0.0
        self._fill(t, y, cj, data, self._map)
        return data

    def jacobian_dense(self, t, y, cj, out: np.ndarray) -> None:
        """The Jacobian into the dense (size, size) array ``out``: the CSC values scattered through a flat index
        fixed with the pattern (no sparse matrix built per evaluation)."""
        if self._dense_index is None:
            self._dense_index = self._csc_rows * self.layout.size + self._csc_cols
            self._dense_data = np.zeros(self.nnz)
        self.jacobian_csc(t, y, cj, self._dense_data)
        out.fill(0.0)
        np.put(out, self._dense_index, self._dense_data)

    def jacobian_matrix(self, t, y, cj) -> sp.csc_matrix:
        J = self.sparsity.copy()
        J.data = self.jacobian_csc(t, y, cj)
        return J

    # ------------------------------------------------------------------ consistent start
    def dashpot_push(self, t, y, banded: bool = False) -> "DashpotPush":
        """d/dt of the algebraic rows at (t, y) along the dashpots' rates: E_a a' + push = 0 gives the algebraic
        derivatives (:meth:`consistent_yp`), and [E_a, push] is the arclength leg's system (transient/fold.py).
        The stiffness E_a as a CSC matrix, or ``banded`` as a :class:`~dedae.discrete.bordered.BorderedBand` (the
        shape block banded, the pressure row and column its border). Either form comes straight from the
        Jacobian's CSC values through index maps fixed with the pattern (no n x n matrix built and sliced per
        call)."""
        L = self.layout
        mem = self.membrane
        q = self.split(y)[0]
        evaluated = self._evaluate(t, y, hessian=True)  # the Jacobian below reuses these cell terms
        r1, r2 = dashpot_rates(mem.material, evaluated[0].resp)
        rates = np.concatenate([r1.ravel(), r2.ravel()])
        maps = self._push_maps()
        data = maps.data
        data[:] = 0.0
        self._fill(t, y, 0.0, data, self._map, evaluated)
        values = data[maps.k_aa]
        if banded:
            stiffness = self._banded_stiffness(maps, values)
        else:
            stiffness = sp.csc_matrix((values[maps.csc_order], maps.csc_indices, maps.csc_indptr),
                                      shape=(maps.n_a, maps.n_a))
        push = np.bincount(maps.row_ad, weights=data[maps.k_ad] * rates[maps.col_ad], minlength=maps.n_a)
        # explicit time dependence only through phi(t), in the force rows (the first n_shape algebraic ones)
        push[: L.n_shape] += mem.electric_gradient(q, self.voltage(t)) * self.voltage.rate_at(t)
        return DashpotPush(stiffness=stiffness, push=push, rates=rates)

    @staticmethod
    def _banded_stiffness(maps: "_PushMaps", values) -> BorderedBand:
        hb, n_s, n_a = maps.half_band, maps.n_shape, maps.n_a
        m = n_a - n_s
        band = np.zeros((hb + 1) * n_s)
        band[maps.flat_band] = values[maps.k_band]
        border = np.zeros(n_a * n_a)
        border[maps.flat_border] = values[maps.k_border]
        border = border.reshape(n_a, n_a)
        return BorderedBand(band.reshape(hb + 1, n_s), border[:n_s, n_s:], border[n_s:, :n_s],
                            np.ascontiguousarray(border[n_s:, n_s:]))

    def _push_maps(self) -> "_PushMaps":
        """Where E_a's entries and E_zeta's lie among the Jacobian's CSC values (fixed with the pattern)."""
        if self._push_maps_cache is None:
            L = self.layout
            rows, cols = self._csc_rows, self._csc_cols
            local_alg = np.full(L.size, -1, dtype=np.int64)
            local_alg[L.algebraic] = np.arange(len(L.algebraic))
            local_dif = np.full(L.size, -1, dtype=np.int64)
            local_dif[np.r_[L.zeta1, L.zeta2]] = np.arange(L.size - len(L.algebraic))
            ra, ca, cd = local_alg[rows], local_alg[cols], local_dif[cols]
            aa = (ra >= 0) & (ca >= 0)
            ad = (ra >= 0) & (cd >= 0)
            n_a = len(L.algebraic)
            order = np.lexsort((ra[aa], ca[aa]))  # E_a's entries in CSC order of its local numbering
            # banded form: the algebraic unknowns are the shape (0 .. n_shape - 1) then the pressure
            n_s = L.n_shape
            r_aa, c_aa = ra[aa], ca[aa]
            shape_block = (r_aa < n_s) & (c_aa < n_s)
            upper = shape_block & (r_aa <= c_aa)  # the shape block is symmetric (the residual is a gradient)
            half = int(np.max(c_aa[upper] - r_aa[upper]))
            self._push_maps_cache = _PushMaps(
                n_shape=n_s, half_band=half, k_band=np.flatnonzero(upper),
                flat_band=(half + r_aa[upper] - c_aa[upper]) * n_s + c_aa[upper],
                k_border=np.flatnonzero(~shape_block), flat_border=r_aa[~shape_block] * n_a + c_aa[~shape_block],
                n_a=n_a, k_aa=np.flatnonzero(aa), k_ad=np.flatnonzero(ad),
                row_ad=ra[ad], col_ad=cd[ad], csc_order=order, csc_indices=ra[aa][order].astype(np.int32),
                csc_indptr=np.concatenate([[0], np.cumsum(np.bincount(ca[aa], minlength=n_a))]).astype(np.int32),
                data=np.zeros(self.nnz))
        return self._push_maps_cache

    def consistent_yp(self, t, y) -> np.ndarray:
        """yp with the dashpot rates and the algebraic derivatives from d/dt of the algebraic equations."""
        import scipy.sparse.linalg as spla

        L = self.layout
        d = self.dashpot_push(t, y)
        yp = np.zeros(L.size)
        yp[np.r_[L.zeta1, L.zeta2]] = d.rates
        yp[L.algebraic] = spla.spsolve(d.stiffness, -d.push)
        return yp
