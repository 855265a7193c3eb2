"""The discrete membrane: energy, its exact gradient and Hessian, the enclosed volume (docs/numerics.md).

Per cell j (nodes j, j+1): l1 = |(dx, dz)| / dX, l2 = (x_j + x_{j+1}) / (X_j + X_{j+1}).
Discrete energy F = sum_j 2 pi X_mid dX W_hat(l1, l2, zeta, phi); volume V = exact frustum sum
sum_j (pi/3) (z_j - z_{j+1}) (x_j^2 + x_j x_{j+1} + x_{j+1}^2).  The equilibrium equations are
grad F - p grad V = 0, the discrete counterpart of the paper's force balance (2.5), (2.6) including the
dxi/dX terms that the printed eq. (2.16) omits. No 1/X and no 1/sin(theta) appear: the pole is regular.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit

from dedae.discrete.bordered import BorderedBand
from dedae.discrete.grid import Grid
from dedae.discrete.sparse import csc_scatter
from dedae.model.material import Material, PointResponse, response_kernel, response

THIRD_PI = np.pi / 3.0
_NO_BLOCKS = np.empty((0, 4, 4))


@njit(cache=True)
def _kinematics_kernel(q, dX, X_sum, nodes, cells):
    """Node coordinates from the unknowns (grid.py's layout) into nodes = (x, z) and per cell
    cells = (dx, dz, length, l1, l2)."""
    N = dX.size
    x = nodes[0]
    z = nodes[1]
    x[0] = 0.0
    z[0] = q[0]
    for i in range(1, N):
        x[i] = q[2 * i - 1]
        z[i] = q[2 * i]
    x[N] = 1.0
    z[N] = 0.0
    for j in range(N):
        dx = x[j + 1] - x[j]
        dz = z[j + 1] - z[j]
        length = np.sqrt(dx * dx + dz * dz)
        cells[0, j] = dx
        cells[1, j] = dz
        cells[2, j] = length
        cells[3, j] = length / dX[j]
        cells[4, j] = (x[j + 1] + x[j]) / X_sum[j]


@njit(cache=True)
def _cell_kernel(x, z, dx, dz, length, l1, l2, dX, X_sum, weight, S1, S2, H11, H12, H22, hessian,
                 dl1, dl2, grad, hess, vgrad, vhess):
    """Per cell j, u = (x_j, z_j, x_j+1, z_j+1): d l1/du, d l2/du, the local gradient w (W1 dl1 + W2 dl2) with
    W_i = S_i / l_i, and with ``hessian`` the local Hessian w (sum_ij W_ij dl_i dl_j^T + W1 D^T (I - n n^T) D / (L dX))
    (W11 = (H11 - S1)/l1^2, W12 = H12/(l1 l2), W22 = (H22 - S2)/l2^2); the frustum volume's gradient and Hessian.
    Returns the enclosed volume (exact frustum sum)."""
    V = 0.0
    for j in range(dX.size):
        inv = 1.0 / (length[j] * dX[j])
        nx = dx[j] * inv
        nz = dz[j] * inv
        dl1[j, 0] = -nx
        dl1[j, 1] = -nz
        dl1[j, 2] = nx
        dl1[j, 3] = nz
        c2 = 1.0 / X_sum[j]
        dl2[j, 0] = c2
        dl2[j, 1] = 0.0
        dl2[j, 2] = c2
        dl2[j, 3] = 0.0
        w = weight[j]
        W1 = S1[j] / l1[j]
        W2 = S2[j] / l2[j]
        for a in range(4):
            grad[j, a] = w * (W1 * dl1[j, a] + W2 * dl2[j, a])
        # frustum: (pi/3) h (a^2 + a b + b^2), h = z_j - z_j+1
        xa = x[j]
        xb = x[j + 1]
        h = z[j] - z[j + 1]
        sq = xa * xa + xa * xb + xb * xb
        V += THIRD_PI * h * sq
        vgrad[j, 0] = THIRD_PI * h * (2.0 * xa + xb)
        vgrad[j, 1] = THIRD_PI * sq
        vgrad[j, 2] = THIRD_PI * h * (xa + 2.0 * xb)
        vgrad[j, 3] = -THIRD_PI * sq
        if not hessian:
            continue
        W11 = (H11[j] - S1[j]) / (l1[j] * l1[j])
        W12 = H12[j] / (l1[j] * l2[j])
        W22 = (H22[j] - S2[j]) / (l2[j] * l2[j])
        for a in range(4):
            r1 = W11 * dl1[j, a] + W12 * dl2[j, a]
            r2 = W12 * dl1[j, a] + W22 * dl2[j, a]
            for b in range(4):
                hess[j, b, a] = dl1[j, b] * r1 + dl2[j, b] * r2
        # curvature of the segment length: D^T (I - n n^T) D / (L dX), n the unit tangent
        tx = dx[j] / length[j]
        tz = dz[j] / length[j]
        c = W1 * inv
        pxx = c * (1.0 - tx * tx)
        pxz = -c * tx * tz
        pzz = c * (1.0 - tz * tz)
        for o in range(2):
            sgn = 1.0 if o == 0 else -1.0
            for (ra, ca) in ((0, 2 * o), (2, 2 - 2 * o)):
                hess[j, ra, ca] += sgn * pxx
                hess[j, ra, ca + 1] += sgn * pxz
                hess[j, ra + 1, ca] += sgn * pxz
                hess[j, ra + 1, ca + 1] += sgn * pzz
        for a in range(4):
            for b in range(4):
                hess[j, a, b] *= w
                vhess[j, a, b] = 0.0
        vhess[j, 0, 0] = 2.0 * THIRD_PI * h
        vhess[j, 2, 2] = 2.0 * THIRD_PI * h
        vhess[j, 0, 2] = vhess[j, 2, 0] = THIRD_PI * h
        vhess[j, 0, 1] = vhess[j, 1, 0] = THIRD_PI * (2.0 * xa + xb)
        vhess[j, 0, 3] = vhess[j, 3, 0] = -THIRD_PI * (2.0 * xa + xb)
        vhess[j, 2, 1] = vhess[j, 1, 2] = THIRD_PI * (xa + 2.0 * xb)
        vhess[j, 2, 3] = vhess[j, 3, 2] = -THIRD_PI * (xa + 2.0 * xb)
    return V


@njit(cache=True)
def cell_terms_kernel(q, z1, z2, phi, hessian, dX, X_sum, weight, k, jlim, shares, jlims, nodes, cells, point,
                      branch, dl1, dl2, grad, hess, vgrad, vhess):
    """:meth:`Membrane.cell_terms` in one compiled pass into the caller's arrays: kinematics (``nodes``,
    ``cells``), response (``point``, ``branch``), local derivatives; returns the enclosed volume."""
    _kinematics_kernel(q, dX, X_sum, nodes, cells)
    response_kernel(cells[3], cells[4], z1, z2, k, jlim, shares, jlims, phi, hessian, point, branch)
    if hessian:
        H11, H12, H22 = point[4], point[5], point[6]
    else:  # unread without the Hessian
        H11 = H12 = H22 = point[1]
    return _cell_kernel(nodes[0], nodes[1], cells[0], cells[1], cells[2], cells[3], cells[4], dX, X_sum, weight,
                        point[1], point[2], H11, H12, H22, hessian, dl1, dl2, grad, hess, vgrad, vhess)


@njit(cache=True)
def force_kernel(q, z1, z2, phi, p, dX, X_sum, weight, dofs, k, jlim, shares, jlims, nodes, cells, point, branch,
                 dl1, dl2, grad, vgrad, no_blocks, force):
    """grad F - p grad V at q (the DAE's force rows, module docstring) into ``force``, in one compiled pass: the
    kinematics into ``nodes``/``cells``, the response into ``point``/``branch`` (branch[0..1]: each branch's
    stresses, for the dashpot rates), the local gradients into ``dl1``, ``dl2``, ``grad``, ``vgrad`` (the work
    arrays of :meth:`Membrane.cell_terms`, preallocated by the caller; ``no_blocks`` an empty (0, 4, 4) array).
    Returns the enclosed volume."""
    # False, but not the constant False: numba compiles a copy of a kernel specialised on a literal argument
    # (seconds for the response), where a run-time flag shares cell_terms_kernel's compiled version
    hessian = no_blocks.shape[0] > 0
    V = cell_terms_kernel(q, z1, z2, phi, hessian, dX, X_sum, weight, k, jlim, shares, jlims, nodes, cells, point,
                          branch, dl1, dl2, grad, no_blocks, vgrad, no_blocks)
    for i in range(force.size):  # loops: a slice assignment costs seconds of compilation
        force[i] = 0.0
    for j in range(dX.size):
        for a in range(4):
            d = dofs[j, a]
            if d >= 0:
                force[d] += grad[j, a] - p * vgrad[j, a]
    return V


def _dashpot_field(zeta, nb: int, n: int) -> np.ndarray:
    """The dashpot log-stretches as a contiguous (branches, cells) array (None: all zero)."""
    if zeta is None:
        return np.zeros((nb, n))
    return np.ascontiguousarray(np.asarray(zeta, dtype=float).reshape(nb, n))


def _frustums(x, z, hessian: bool = True):
    """Volume under the polygonal meridian (exact frustum sum), its local gradient and Hessian per cell."""
    a, b = x[:-1], x[1:]
    h = z[:-1] - z[1:]
    s = a * a + a * b + b * b
    g = np.empty((len(a), 4))
    g[:, 0] = THIRD_PI * h * (2 * a + b)
    g[:, 1] = THIRD_PI * s
    g[:, 2] = THIRD_PI * h * (a + 2 * b)
    g[:, 3] = -THIRD_PI * s
    V = float(THIRD_PI * np.sum(h * s))
    if not hessian:
        return V, g, None
    H = np.zeros((len(a), 4, 4))
    H[:, 0, 0] = 2 * THIRD_PI * h
    H[:, 2, 2] = 2 * THIRD_PI * h
    H[:, 0, 2] = H[:, 2, 0] = THIRD_PI * h
    H[:, 0, 1] = H[:, 1, 0] = THIRD_PI * (2 * a + b)
    H[:, 0, 3] = H[:, 3, 0] = -THIRD_PI * (2 * a + b)
    H[:, 2, 1] = H[:, 1, 2] = THIRD_PI * (a + 2 * b)
    H[:, 2, 3] = H[:, 3, 2] = -THIRD_PI * (a + 2 * b)
    return V, g, H


@dataclass(frozen=True)
class Kinematics:
    x: np.ndarray
    z: np.ndarray
    dx: np.ndarray
    dz: np.ndarray
    length: np.ndarray
    l1: np.ndarray
    l2: np.ndarray


@dataclass(frozen=True)
class CellTerms:
    """Per-cell local derivative pieces, reused by the equilibrium solvers and the DAE Jacobian."""

    kin: Kinematics
    resp: PointResponse
    dl1: np.ndarray  # (cells, 4): d l1 / d(x_j, z_j, x_j+1, z_j+1)
    dl2: np.ndarray  # (cells, 4)
    grad: np.ndarray  # (cells, 4): local gradient of the cell energy
    hess: np.ndarray | None  # (cells, 4, 4): local Hessian of the cell energy
    volume: float  # enclosed volume V
    vgrad: np.ndarray  # (cells, 4): local gradient of each frustum's volume
    vhess: np.ndarray | None  # (cells, 4, 4)


class Membrane:
    """Discrete membrane on a grid with a material; physics only (no solver, no I/O)."""

    def __init__(self, grid: Grid, material: Material):
        self.grid = grid
        self.material = material
        self.n = grid.n_unknowns
        self.weight = grid.cell_weight
        self.dX = grid.dX
        self.X_sum = grid.X_sum
        self.dofs = grid.cell_dofs()
        self.valid = self.dofs >= 0
        self._dofs_safe = np.where(self.valid, self.dofs, 0)
        # COO pattern of the q-q Hessian: every (a, b) pair of valid local dofs of every cell
        rows = np.repeat(self.dofs[:, :, None], 4, axis=2)
        cols = np.repeat(self.dofs[:, None, :], 4, axis=1)
        self._hmask = (rows >= 0) & (cols >= 0)
        self.h_rows = rows[self._hmask]
        self.h_cols = cols[self._hmask]
        upper = self.h_rows <= self.h_cols
        self._band_pos = np.where(upper, (3 + self.h_rows - self.h_cols) * self.n + self.h_cols, 4 * self.n)
        self.mass = grid.node_mass
        self.inv_sqrt_mass = 1.0 / np.sqrt(self.mass)  # M^-1/2: the indicator's scaling
        self._csc_buffer = None  # scaled_csc's pattern, built on first use

    # ---------------------------------------------------------------- kinematics and volume
    def kinematics(self, q: np.ndarray) -> Kinematics:
        N = self.grid.cells
        nodes = np.empty((2, N + 1))
        cells = np.empty((5, N))
        _kinematics_kernel(np.asarray(q, dtype=float), self.dX, self.X_sum, nodes, cells)
        return Kinematics(nodes[0], nodes[1], cells[0], cells[1], cells[2], cells[3], cells[4])

    def volume(self, q: np.ndarray) -> float:
        x, z = self.grid.split(q)
        a, b = x[:-1], x[1:]
        return float(THIRD_PI * np.sum((z[:-1] - z[1:]) * (a * a + a * b + b * b)))

    @staticmethod
    def stretch_derivatives(kin: "Kinematics", dX, X_sum):
        """d l1 / du and d l2 / du per cell, u = (x_j, z_j, x_j+1, z_j+1)."""
        inv = 1.0 / (kin.length * dX)
        dl1 = np.empty((len(kin.l1), 4))
        dl1[:, 0] = -kin.dx * inv
        dl1[:, 1] = -kin.dz * inv
        dl1[:, 2] = kin.dx * inv
        dl1[:, 3] = kin.dz * inv
        dl2 = np.zeros((len(kin.l1), 4))
        dl2[:, 0] = dl2[:, 2] = 1.0 / X_sum
        return dl1, dl2, inv

    def electric_gradient(self, q, phi: float) -> np.ndarray:
        """d(grad F)/d phi: W_hat's electric term is -(phi^2/2) l1^2 l2^2 (paper 2.10, 2.11)."""
        kin = self.kinematics(q)
        dl1, dl2, _ = self.stretch_derivatives(kin, self.dX, self.X_sum)
        el = kin.l1 * kin.l1 * kin.l2 * kin.l2
        loc = self.weight[:, None] * ((-el / kin.l1)[:, None] * dl1 + (-el / kin.l2)[:, None] * dl2)
        return 2.0 * phi * self.assemble_vector(loc)

    def volume_cells(self, q: np.ndarray, hessian: bool = True):
        """Local gradient (cells, 4) and Hessian (cells, 4, 4) of each frustum's volume."""
        x, z = self.grid.split(q)
        _, g, H = _frustums(x, z, hessian)
        return g, H

    def volume_gradient(self, q: np.ndarray) -> np.ndarray:
        g, _ = self.volume_cells(q)
        return self.assemble_vector(g)

    # ---------------------------------------------------------------- energy
    def cell_terms(self, q, zeta1=None, zeta2=None, phi: float = 0.0, hessian: bool = True) -> CellTerms:
        """Local energy derivatives of every cell (docs/numerics.md: the residual is the exact gradient), in one
        compiled pass (:func:`cell_terms_kernel`) into fresh arrays."""
        N = self.grid.cells
        mat = self.material
        nb = mat.n_branches
        shares, jlims = mat.branch_arrays()
        nodes = np.empty((2, N + 1))
        cells = np.empty((5, N))
        point = np.empty((7 if hessian else 4, N))
        branch = np.empty((5 if hessian else 2, nb, N))
        dl1 = np.empty((N, 4))
        dl2 = np.empty((N, 4))
        grad = np.empty((N, 4))
        vgrad = np.empty((N, 4))
        hess = np.empty((N, 4, 4)) if hessian else _NO_BLOCKS
        vhess = np.empty((N, 4, 4)) if hessian else _NO_BLOCKS
        V = cell_terms_kernel(np.asarray(q, dtype=float), _dashpot_field(zeta1, nb, N), _dashpot_field(zeta2, nb, N),
                              float(phi), hessian, self.dX, self.X_sum, self.weight, float(mat.k), float(mat.jlim),
                              shares, jlims, nodes, cells, point, branch, dl1, dl2, grad, hess, vgrad, vhess)
        kin = Kinematics(nodes[0], nodes[1], cells[0], cells[1], cells[2], cells[3], cells[4])
        resp = PointResponse.of_arrays(point, branch, hessian)
        if not hessian:
            hess = vhess = None
        return CellTerms(kin, resp, dl1, dl2, grad, hess, V, vgrad, vhess)

    def energy(self, q, zeta1=None, zeta2=None, phi: float = 0.0) -> float:
        kin = self.kinematics(q)
        resp = response(self.material, kin.l1, kin.l2, zeta1, zeta2, phi, second=False)
        return float(np.sum(self.weight * resp.W))

    # ---------------------------------------------------------------- assembly
    def assemble_vector(self, local: np.ndarray) -> np.ndarray:
        return np.bincount(self._dofs_safe[self.valid], weights=local[self.valid], minlength=self.n)

    def hessian_values(self, local: np.ndarray) -> np.ndarray:
        """COO values matching (h_rows, h_cols) from local (cells, 4, 4) blocks."""
        return local[self._hmask]

    def sparse(self, local: np.ndarray, extra_diag: np.ndarray | None = None) -> sp.csc_matrix:
        vals = self.hessian_values(local)
        if extra_diag is not None:
            r = np.concatenate([self.h_rows, np.arange(self.n)])
            vals = np.concatenate([vals, extra_diag])
            return sp.csc_matrix((vals, (r, np.concatenate([self.h_cols, np.arange(self.n)]))), shape=(self.n, self.n))
        return sp.csc_matrix((vals, (self.h_rows, self.h_cols)), shape=(self.n, self.n))

    def bordered_band(self, local: np.ndarray, column: np.ndarray, row: np.ndarray, corner: float) -> BorderedBand:
        """[[H, column], [row^T, corner]] with H (symmetric, from the local Hessian blocks) in band storage, for
        :func:`dedae.discrete.bordered.solve_bordered`."""
        return BorderedBand(self.banded_upper(local), np.reshape(column, (-1, 1)), np.reshape(row, (1, -1)),
                            np.array([[float(corner)]]))

    def scaled_csc(self, local: np.ndarray, shift: float) -> sp.csc_matrix:
        """M^-1/2 H M^-1/2 - shift I as a CSC matrix (M the lumped reference area: the indicator's metric).

        Kept for callers outside the indicator (which now factors the banded form, discrete.bordered.band_ldlt);
        the CSC pattern is built on the first call. One cached matrix filled in place: valid until the next call."""
        if self._csc_buffer is None:
            pat, csc_map, position = csc_scatter(self.h_rows, self.h_cols, (self.n, self.n))
            self._csc_map, self._csc_nnz = csc_map, pat.nnz
            self._csc_diag = position(np.arange(self.n), np.arange(self.n))
            self._csc_scale = self.inv_sqrt_mass[self.h_rows] * self.inv_sqrt_mass[self.h_cols]
            self._csc_buffer = pat.copy()
        data = np.bincount(self._csc_map, weights=self.hessian_values(local) * self._csc_scale,
                           minlength=self._csc_nnz)
        data[self._csc_diag] -= shift
        self._csc_buffer.data[:] = data
        return self._csc_buffer

    def banded_upper(self, local: np.ndarray) -> np.ndarray:
        """Symmetric banded storage (upper form, u = 3) for scipy.linalg's *_banded routines."""
        vals = self.hessian_values(local)
        ab = np.bincount(self._band_pos, weights=vals, minlength=4 * self.n + 1)[: 4 * self.n]
        return ab.reshape(4, self.n)

    # ---------------------------------------------------------------- outputs
    def fields(self, q, zeta1=None, zeta2=None, phi: float = 0.0) -> dict:
        """Per-node and per-cell fields for output: x, z, l1, l2, sigma1, sigma2, true field, lock."""
        kin = self.kinematics(q)
        return self.fields_of(kin, response(self.material, kin.l1, kin.l2, zeta1, zeta2, phi, second=False), phi)

    @staticmethod
    def fields_of(kin: "Kinematics", resp: PointResponse, phi: float) -> dict:
        return {"x": kin.x, "z": kin.z, "l1": kin.l1, "l2": kin.l2, "sigma1": resp.S[0], "sigma2": resp.S[1],
                "field": phi * kin.l1 * kin.l2, "lock": resp.lock}

    def pole_stretch(self, q) -> float:
        """x_1 / X_1: the hoop stretch of the pole cell (l1 = l2 at the pole to O(dX^2))."""
        return float(q[1] / self.grid.nodes[1]) if self.grid.cells > 1 else 1.0

    def is_convex(self, q, tol: float = 1e-7) -> bool:
        """True when the meridian's tangent angle turns one way only (no bulge, no inflection)."""
        kin = self.kinematics(q)
        ang = np.unwrap(np.arctan2(kin.dz, kin.dx))
        # the pole tangent is horizontal (theta(0) = 0): a first cell that rises is a dimple
        return bool(np.all(np.diff(np.concatenate([[0.0], ang])) <= tol))
