"""Periodic ends of the elastic layer (ends = 'periodic', docs/layer.md "Periodic ends"): each P1
node on x = W (a slave) is the node on x = 0 at the same y (its master), u_slave = u_master,
imposed on the assembled system by a row transformation (no multi-point constraint library:
pure PETSc, the same on every dolfinx version).

    pairs = dof_pairs(forms, ("w", "chi", "a"))   # (slaves, masters): global dofs of forms.V
    rows = PeriodicRows(pairs, layout, u_owned, comm)   # what fem_gouge.solver uses

With T the matrix that adds each slave row to its master row and zeroes the slave row, and C
the slave rows w_s (e_s - e_m) (w_s the slave row's weight), the residual F and Jacobian J of
the free layer become

    F_p = T F + C u / dt,     J_p = T J T^t + C / dt,

so the master row is the equation of the whole periodic node (both halves of its test
function, weight w_m + w_s) and the slave row, after the solver's row scaling dt/(w_s scale),
reads (u_s - u_m)/scale.  T^t (the identity with each slave's column moved onto its master's:
T^t v is v with each slave entry replaced by its master's) makes J_p the Jacobian of F_p along
periodic updates, which is all Newton needs from a periodic iterate (a Newton update then
satisfies the slave rows, u_s - u_m = 0, so J_p and the full T J + C/dt give the same update);
unlike T J + C/dt it is the periodic mesh's own matrix in the master rows (no column of a slave
beside that of its master: BoomerAMG on the elastic block needs that; with T J + C/dt the
field-split Krylov solver did not converge in 1000 iterations), the time term of a master row
is its identity, and the slave unknowns appear in the slave rows only.  Driven rows (the w
nodes at |y| = L) are given data and get no pair.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from . import compat
from .layer import x_extent
from .mesh import y_extent
from .params import ParameterError


def dof_pairs(forms, names, tol: float = 1e-9):
    """(slaves, masters): for the P1 components `names` of forms.V (ElasticForms), the global
    dofs of V of their nodes on x = x_max and x = x_min with the same y (to tol times the
    layer's size), driven rows left out; sorted by slave, the same on every rank (collective).
    ParameterError if the two ends' nodes do not match (the mesh is not periodic)."""
    comm, V = forms.comm, forms.V
    f0 = compat.node_range(V)[0] * compat.block_size(V)
    driven = forms.row_layout().driven
    x0, x1 = x_extent(forms.mesh)
    y0, y1 = y_extent(forms.mesh)
    eps = tol * max(x1 - x0, y1 - y0)
    slaves, masters = [], []
    for name in names:
        dofs = forms.owned(name)
        keep = ~np.isin(dofs, driven)
        xy = compat.dof_coordinates(forms.sub[name][0])[:len(dofs)][keep]
        dofs = dofs[keep] + f0
        ends = []
        for x_end in (x1, x0):
            at = np.abs(xy[:, 0] - x_end) <= eps
            y = np.concatenate(comm.allgather(xy[at, 1]))
            g = np.concatenate(comm.allgather(dofs[at]))
            order = np.argsort(y, kind="stable")
            ends.append((y[order], g[order]))
        (ys, gs), (ym, gm) = ends
        if len(ys) != len(ym) or np.abs(ys - ym).max(initial=0.0) > eps:
            raise ParameterError(
                f"ends = 'periodic': the mesh's {name} nodes on x = {x1:g} ({len(ys)}) do not "
                f"match those on x = {x0:g} ({len(ym)}) at the same y; a periodic layer needs a "
                "periodic mesh (the built-in one is; a msh_file needs gmsh's Periodic Curve)")
        slaves.append(gs)
        masters.append(gm)
    slaves, masters = np.concatenate(slaves), np.concatenate(masters)
    order = np.argsort(slaves)
    return slaves[order], masters[order]


class PeriodicRows:
    """The row transformation of the module docstring on the solver's field rows (global
    numbering: each rank's n owned rows in rank order, f0 its first, N in all).  pairs:
    (slaves, masters) of RowLayout.periodic; weight: the layout's weight per owned row;
    u_owned: the owned entries of the unknowns (a view that stays valid: the residual's C u
    reads it)."""

    def __init__(self, pairs, weight: np.ndarray, u_owned: np.ndarray, comm, f0: int, N: int):
        n = len(weight)
        self.f0 = f0
        slaves, masters = (np.asarray(p, dtype=np.int64) for p in pairs)
        mine = (slaves >= f0) & (slaves < f0 + n)
        self.slaves = slaves[mine] - f0                   # local rows
        self.slave_masters = masters[mine]                # their masters, global
        of_mine = (masters >= f0) & (masters < f0 + n)
        self.masters = masters[of_mine] - f0              # local rows
        self.master_slaves = slaves[of_mine]              # their slaves, global
        rows = np.arange(n, dtype=np.int64)
        free = np.ones(n, dtype=bool)
        free[self.slaves] = False
        one = np.ones(n)

        def matrix(r, c, v):
            return _aij(comm, n, N, np.concatenate(r), np.concatenate(c), np.concatenate(v))

        # T: the identity, each slave row added to its master's and then zeroed
        self.T = matrix((rows[free], self.masters), (rows[free] + f0, self.master_slaves),
                        (one[free], one[self.masters]))
        # T^t: the identity with the slave rows e_m (T^t u: u with each slave set to its master)
        self.Tt = matrix((rows[free], self.slaves), (rows[free] + f0, self.slave_masters),
                         (one[free], one[self.slaves]))
        # C: the slave rows w_s (e_s - e_m)
        w_s = weight[self.slaves]
        self.C = matrix((self.slaves, self.slaves), (self.slaves + f0, self.slave_masters),
                        (w_s, -w_s))
        self._u = PETSc.Vec().createWithArray(u_owned, size=(n, N), comm=comm)
        self._b, self._Cu, self._v, self._out = (self._u.duplicate() for _ in range(4))
        self._TAT = self._A = None
        self._v.array[:] = weight
        self.T.mult(self._v, self._out)            # w_m + w_s on master rows
        self.weight = self._out.array_r.copy()
        self.weight[self.slaves] = w_s

    def vector(self, b: PETSc.Vec, dt: float) -> PETSc.Vec:
        """T b + C u / dt (its own vector, overwritten by the next call)."""
        self.T.mult(b, self._b)
        self.C.mult(self._u, self._Cu)
        self._b.axpy(1.0 / dt, self._Cu)
        return self._b

    def matrix(self, A: PETSc.Mat, dt: float) -> PETSc.Mat:
        """T A T^t + C / dt, A of a fixed sparsity (its own matrix, of a fixed sparsity too,
        overwritten by the next call)."""
        self._TAT = self.T.matMatMult(A, self.Tt, result=self._TAT)
        if self._A is None:
            self._A = self._TAT.duplicate(copy=True)
            self._A.axpy(1.0 / dt, self.C, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        else:
            self._A.zeroEntries()
            self._A.axpy(1.0, self._TAT, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
            self._A.axpy(1.0 / dt, self.C, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        return self._A

    def copy_masters(self, values: np.ndarray) -> np.ndarray:
        """T^t values: values (owned entries, solver numbering) with each slave entry set to its
        master's (a new array; collective)."""
        self._v.array[:] = values
        self.Tt.mult(self._v, self._out)
        return self._out.array_r.copy()

    def slave_rows(self):
        """(local rows, global columns, values) of the slave rows e_s - e_m of the step matrix
        M (dimensionless, fem_gouge.solver): they do not depend on h."""
        ones = np.ones(len(self.slaves))
        return (np.concatenate([self.slaves, self.slaves]),
                np.concatenate([self.slaves + self.f0, self.slave_masters]),
                np.concatenate([ones, -ones]))


def _aij(comm, n: int, N: int, rows, cols, vals) -> PETSc.Mat:
    """The square AIJ matrix (n of N rows on this rank) of the entries (local rows, global
    columns, values), assembled."""
    order = np.lexsort((cols, rows))
    rows, cols, vals = rows[order], cols[order], vals[order]
    ai = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))]).astype(PETSc.IntType)
    aj = cols.astype(PETSc.IntType)
    A = PETSc.Mat().createAIJ(((n, N), (n, N)), comm=comm)
    A.setPreallocationCSR((ai, aj))
    A.setValuesCSR(ai, aj, vals)
    A.assemble()
    return A
