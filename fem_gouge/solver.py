"""One implicit step of the band problem: a PETSc SNES on the bordered system

        [ J_ff  J_fs ] [du]     [R_f]        f = the P1 fields (chi, and a when it evolves)
        [ J_sf  J_ss ] [ds] = - [R_s]        s = the uniform stress (one global unknown)

with the exact Jacobian: J_ff = ufl.derivative of the field residual, J_fs = ufl.diff of its
integrands w.r.t. ufl.variable(s), J_sf = -(ds_rate/d<g>)/|Omega| * ufl.derivative of
int gdot_pl dx_v, and the corner J_ss = 1/dt - (ds_rate/d<g>)/|Omega| int dgdot_pl/ds dx_v.

Why one monolithic AIJ matrix factored by MUMPS (and not a Schur/bordering elimination):
* it is one exact Newton step per iteration with one factorisation and one solve; bordering
  needs two solves against J_ff and an extra scalar division, and loses accuracy when the
  Schur complement J_ss - J_sf J_ff^-1 J_fs is small (which is exactly the stress peak);
* PETSc sees the whole Jacobian, so -snes_test_jacobian, -ksp_view etc. work, and the
  'krylov' option is a PCFIELDSPLIT over the two index sets of index_sets() (fields, s);
* the dense border (one row and one column) costs MUMPS nothing worth mentioning: its ordering
  eliminates the dense node last.
The global numbering is dolfinx's for the fields (blocked per node) and N_f for s, owned by the
last rank, so no renumbering is needed; the field block is copied row-wise (CSR) from the
dolfinx matrix into the bordered matrix, whose sparsity is fixed once.

Linear solvers (NewtonOptions.linear_solver, the scenario option of the same name).
* 'lu' (default): KSPPREONLY + sparse LU of the bordered matrix.  Exact, robust at the stress
  peak, the right choice for 1-D bands and small 2-D layers; its fill and time grow faster than
  linearly with the mesh (nested dissection: ~N^1.5 work in 2-D).
* 'krylov': FGMRES on the bordered matrix preconditioned by PCFIELDSPLIT (Schur, full
  factorisation) over (fields, s): the field block J_ff by one hypre BoomerAMG V-cycle, the 1x1
  Schur complement S = J_ss - J_sf J_ff^-1 J_fs (J_ff^-1 that V-cycle) by one GMRES step, which
  is exact for a 1x1 operator.  Memory and work per iteration linear in N, 2-3 iterations per
  Newton step from 1e4 to 1e6 cells, a step 2-5x cheaper than LU from 1e4 cells on, 1.7x faster
  on 2 ranks than on 1 at 1e6 cells (benchmarks/scaling_2d.py, docs/layer.md): the choice for
  2-D layers and parallel runs.  The linear tolerance KRYLOV_RTOL keeps the Newton iterations
  those of the exact solve.
  Forms without s but with an elliptic block (RowLayout.elliptic: the elastic layer's w) get
  PCFIELDSPLIT Schur over (rest, w) instead: the rest (gamma_pl, chi, a: diagonal-dominated,
  local but for the chi diffusion) by additive Schwarz (overlap 1, ILU(0) on each rank's
  part; on one rank plain ILU(0)), the Schur complement on w by one
  BoomerAMG V-cycle on S_p = A_ww - A_wr B^-1 A_rw, B the 2x2 gamma_pl blocks of each cell
  (_EllipticSchur): the elastic operator softened by the plastic tangent.  ~7-9 Krylov
  iterations per Newton iteration before the peak and once a band spans the layer, where
  BoomerAMG on the whole mixed matrix needed hundreds or did not converge (docs/layer.md).

Rows.  What the solver knows of the field rows comes from the forms' row_layout()
(fem_gouge.forms.RowLayout): the scale of each unknown, the weight of each row, which unknowns
must stay positive, which rows are algebraic (no time term: the elastic layer's equilibrium) and
which are driven ((u - base)/h = a given rate: its boundary displacement), and which unknowns
periodic ends tie (RowLayout.periodic: the solver then works on the rows transformed by
fem_gouge.periodic.PeriodicRows, T A_ff T^t + C/dt and T b_F + C u/dt, a master row weighted
by its whole node).  A band's layout is every row lumped and every unknown positive.

Scaling.  Newton runs on dimensionless unknowns x = u / scale (chi/chi_hat0, a/a0, s/s0; with the
transient closure also Lambda/(2 exp(-1/chi_hat0)) and mu) and
dimensionless residuals dt R_i / (w_i scale_i) (w_i = lumped mass of node i; for s: dt R_s/s0),
i.e. each row is "increment minus dt times rate" in units of its own unknown.  This diagonal
scaling does not change the Newton iterates; it makes the SNES norms (rtol on the residual,
the line search merit) weigh chi, a and s alike instead of being dominated by s in Pa.

Newton with a kept Jacobian (`solve(newton=..., jacobian='kept')`, what the time stepper
uses).  In the scaled unknowns the step Jacobian is exactly T - h K, K the Jacobian of the rates
(the lumped time term T is the identity on the time rows, zero on algebraic ones; with periodic
ends a slave row is its constraint, h-independent like a driven row), so K is kept from the
last fresh evaluation and the matrix for a new h is rebuilt from it without any assembly; the
factorisation is redone only when h changes (PETSc's PCSetUp skips it when the matrix is
unchanged).  The iteration stops when the
stepper's NewtonTest says so, on the update dy: the test runs in the line-search pre-check, where
the update is known before it is applied, and the SNES convergence test reports its verdict; after
an update that passed, the residual at the new iterate (which SNES evaluates but never uses once
converged) is not assembled, so a step of k iterations costs k residuals, not k + 1.  Without a
NewtonTest (`solve()`) it is plain Newton to rtol/atol with a fresh Jacobian at every iteration.

Line search: 'basic' (the full Newton step) after a positivity pre-check that halves the
step until chi > 0, a > 0 (and Lambda > 0) at every node (fem_gouge.numerics.positive_fraction, as
fem_gouge.point does).  Backtracking ('bt', still reachable through PETSc's options database)
was tried first and stalls at the stress peak: the chi source is exponentially
stiff, the merit function ||F||^2 has shallow local minima along the Newton direction, and bt
stops there (DIVERGED_LINE_SEARCH at ||F|| ~ 0.16 with a fixed step where the damped full step
converges quadratically).  The pre-check keeps the iterates in the domain where exp(-1/chi)
and sqrt(1/a) are defined; any other failure (NaN/Inf residual, no convergence in max_it) is
reported as ok=False and the step controller cuts the step.  The residual is set to Inf at
trial points with chi <= 0 or a <= 0 (reachable only through such user options).
"""
from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from . import compat
from .numerics import positive_fraction
from .params import ParameterError
from .periodic import PeriodicRows

KRYLOV_RTOL = 1e-9   # relative residual reduction of one Krylov solve
ELASTIC_SPLIT = {"pc_type": "fieldsplit", "pc_fieldsplit_type": "schur",
                 "pc_fieldsplit_schur_fact_type": "full",
                 "fieldsplit_rest_ksp_type": "preonly", "fieldsplit_rest_pc_type": "asm",
                 "fieldsplit_w_ksp_type": "preonly"}
_REASON = PETSc.SNES.ConvergedReason


@dataclass(frozen=True)
class NewtonOptions:
    """Newton's settings; a run's come from its scenario's [solver] table
    (fem_gouge.scenario.SolverOptions.newton_options), which holds their defaults."""
    rtol: float                  # relative residual reduction
    max_it: int
    linear_solver: str           # 'lu' (sparse LU) or 'krylov' (FGMRES + fieldsplit/BoomerAMG)
    atol: float = 1e-13          # absolute floor on the dimensionless residual 2-norm


class BorderedSolver:
    """Newton (PETSc SNES) for one implicit step (u - base)/h = f(u) of a BandForms system.
    It alone maps the problem's state (set_iterate, set_base, iterate, rate) to the forms and
    to the dimensionless Newton vector (pack, unpack)."""

    def __init__(self, forms, options: NewtonOptions, update_order: np.ndarray | None = None):
        """update_order: the entries of an update in the order the NewtonTest of solve() expects
        them (a problem whose state lists the unknowns otherwise than V, as
        fem_gouge.elastic.ElasticLayerProblem does; None: the solver's own order)."""
        if options.linear_solver not in ("lu", "krylov"):
            raise ParameterError(f"linear_solver = {options.linear_solver!r}: expected 'lu' or "
                                 "'krylov'")
        self.forms, self.options = forms, options
        fm = forms
        self.comm = fm.comm
        self.rank, self.size = self.comm.rank, self.comm.size
        self.owner = self.size - 1           # rank owning s: the last one, after all fields
        V = fm.V
        self.bs = compat.block_size(V)
        self._u_values = compat.values(fm.u)    # the local arrays of forms.u, forms.u_n (fixed)
        self._un_values = compat.values(fm.u_n)
        self.n_f = compat.owned_nodes(V) * self.bs
        self._u_owned = self._u_values[:self.n_f]
        # the storage of forms.s, forms.s_n and forms.dt, read and written in every callback
        # (forms without a global stress have s = s_n = None: zeros stand in)
        self._s_value, self._s_n_value = (np.zeros(()) if c is None else compat.constant_array(c)
                                          for c in (fm.s, fm.s_n))
        self._dt_value = compat.constant_array(fm.dt)
        self.N_f = compat.global_nodes(V) * self.bs
        self.f0 = compat.node_range(V)[0] * self.bs
        self.has_s = fm.evolve_s
        self.n_s = 1 if (self.has_s and self.rank == self.owner) else 0
        self.n_loc = self.n_f + self.n_s
        self.N = self.N_f + (1 if self.has_s else 0)

        # compiled forms
        self.F_c = compat.form(fm.F)
        self.J_c = compat.form(fm.J)
        self.b_F = compat.create_vector(self.F_c)
        self.A_ff = compat.create_matrix(self.J_c)
        if fm.jacobian_pattern is not None:
            self.A_ff = _cut_layout(self.A_ff, compat.form(fm.jacobian_pattern))
        if self.has_s:
            self.F_ds_c = compat.form(fm.F_ds)
            self.G_c = compat.form(fm.G)
            self.G_du_c = compat.form(fm.G_du)
            self.G_ds_c = compat.form(fm.G_ds)
            self.b_F_ds = compat.create_vector(self.F_ds_c)
            self.b_G_du = compat.create_vector(self.G_du_c)
        layout = fm.row_layout()
        # periodic ends: the system's rows transformed (fem_gouge.periodic); None: free ends
        self._periodic = None if layout.periodic is None else PeriodicRows(
            layout.periodic, layout.weight, self._u_owned, self.comm, self.f0, self.N_f)
        self.w = layout.weight if self._periodic is None else self._periodic.weight
        self._positive = slice(0, self.n_f) if layout.positive is None else layout.positive
        self._driven, self._driven_rate = layout.driven, layout.driven_rate
        self._elliptic, self._flux_blocks = layout.elliptic, layout.flux_blocks

        # dimensionless scaling
        sc = fm.scales
        self.x_scale = np.concatenate([layout.scale, [sc.s] * self.n_s])
        self.r_unit = np.concatenate([1.0 / (self.w * self.x_scale[:self.n_f]),
                                      [1.0 / sc.s] * self.n_s])   # times dt at evaluation
        self._x_scale_f = self.x_scale[:self.n_f]
        # dt * r_unit for the dt of _row_scale_dt (dt changes between solves only)
        self._row_scale = np.empty(self.n_loc)
        self._row_scale_f = self._row_scale[:self.n_f]
        self._row_scale_dt = None
        self._dy = np.empty(self.n_loc)           # the update in physical units
        self._update_order = update_order

        # PETSc objects
        self.x = PETSc.Vec().createMPI((self.n_loc, self.N), comm=self.comm)
        self.r = self.x.duplicate()
        # the scale of every field unknown (global numbering: the ranks' owned ranges in order)
        self._global_col_scale = layout.scale if self.size == 1 else np.concatenate(
            self.comm.allgather(layout.scale))
        self._build_matrix(layout)
        self._jacobian_mode = "every"        # 'every' iteration, 'fresh' at the first, 'kept'
        self._newton, self._newton_it, self._verdict = None, 0, None
        self._convergence_test = None        # (test, max_it) last set on the SNES
        self._K = np.zeros_like(self._vals)  # the kept rate Jacobian K (CSR values of M)
        self._K_h, self._K_valid = None, False
        self._schur = None                   # the elliptic block's Schur preconditioner
        self.snes = self._make_snes()
        self.total_its = 0
        self.total_linear = 0
        self.jacobian_evaluations = 0        # assemblies of the Jacobian
        self.matrix_updates = 0              # changes of M, each one factorisation (LU)

    # --- the bordered matrix ------------------------------------------------------------------
    def _field_matrix(self, dt: float) -> PETSc.Mat:
        """The assembled field Jacobian, transformed for periodic ends."""
        compat.assemble_matrix_into(self.A_ff, self.J_c)
        return self.A_ff if self._periodic is None else self._periodic.matrix(self.A_ff, dt)

    def _build_matrix(self, layout):
        ai, aj, _ = self._field_matrix(float(self._dt_value)).getValuesCSR()
        ai = np.asarray(ai, dtype=np.int64)
        aj = np.asarray(aj, dtype=np.int64)
        nrow = self.n_f
        counts = np.diff(ai)
        extra = 1 if self.has_s else 0
        new_ai = ai + extra * np.arange(nrow + 1)
        rows_of_entry = np.repeat(np.arange(nrow), counts)
        self._pos_ff = np.arange(len(aj)) + extra * rows_of_entry     # where J_ff entries go
        new_aj = np.empty(new_ai[-1], dtype=np.int64)
        new_aj[self._pos_ff] = aj
        if self.has_s:
            self._pos_fs = new_ai[1:] - 1                               # the s column
            new_aj[self._pos_fs] = self.N_f
        if self.n_s:
            new_ai = np.concatenate([new_ai, [new_ai[-1] + self.N]])
            new_aj = np.concatenate([new_aj, np.arange(self.N)])
        self._ai = new_ai.astype(PETSc.IntType)
        self._aj = new_aj.astype(PETSc.IntType)
        self._rows_of_entry = rows_of_entry
        self._ff_col_scale = self._global_col_scale[aj]
        self._vals = np.zeros(len(new_aj))
        # T, the part of M that does not depend on h, in its CSR layout: I on the time rows
        # (zero on algebraic ones); periodic ends: the slave rows (PeriodicRows.slave_rows)
        self._identity = np.zeros(len(new_aj))
        rows = np.repeat(np.arange(len(new_ai) - 1), np.diff(new_ai))
        self._identity[new_aj == rows + self.f0] = 1.0
        if layout.algebraic is not None:
            self._identity[self._entries_of(new_ai, layout.algebraic)] = 0.0
        fixed = [] if layout.driven is None else [layout.driven]     # rows M takes from T
        if self._periodic is not None:
            r, c, v = self._periodic.slave_rows()
            self._identity[self._entries_of(new_ai, self._periodic.slaves)] = 0.0
            self._identity[self._positions(r, c, "a periodic pair's entry is")] = v
            fixed.append(self._periodic.slaves)
        self._fixed_entries = self._entries_of(new_ai, np.concatenate(fixed)) if fixed else None
        M = PETSc.Mat().createAIJ(((self.n_loc, self.N), (self.n_loc, self.N)), comm=self.comm)
        M.setPreallocationCSR((self._ai, self._aj))
        M.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        # every rank sets its own rows only (setValuesCSR): no rendezvous in MatAssemblyBegin
        M.setOption(PETSc.Mat.Option.NO_OFF_PROC_ENTRIES, True)
        M.assemble()
        self.M = M

    def _positions(self, rows: np.ndarray, cols: np.ndarray, what: str) -> np.ndarray:
        """Positions in M's CSR arrays (_ai, _aj) of the entries (local row, global column),
        in the shape of rows; RuntimeError naming `what` if one is not in the sparsity (M's
        CSR keys row * N + column ascend)."""
        ai = np.asarray(self._ai, dtype=np.int64)
        keys = np.repeat(np.arange(len(ai) - 1, dtype=np.int64), np.diff(ai)) * self.N \
            + np.asarray(self._aj, dtype=np.int64)
        want = np.asarray(rows, dtype=np.int64) * self.N + np.asarray(cols, dtype=np.int64)
        pos = np.searchsorted(keys, want)
        if not np.array_equal(keys[np.minimum(pos, len(keys) - 1)], want):
            raise RuntimeError(f"{what} not in the Jacobian's sparsity")
        return pos

    @staticmethod
    def _entries_of(ai: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Positions in the CSR arrays of every entry of the local rows `rows`."""
        rows = np.asarray(rows, dtype=np.int64)
        counts = ai[rows + 1] - ai[rows]
        starts = np.repeat(ai[rows] - np.cumsum(counts) + counts, counts)
        return starts + np.arange(counts.sum())

    # --- state <-> Newton vector ----------------------------------------------------------------
    def pack(self, out: np.ndarray | None = None) -> np.ndarray:
        """The current fields (and s) as the local part of the dimensionless Newton vector
        (written into `out` if given)."""
        if out is None:
            out = np.empty(self.n_loc)
        np.divide(self._u_owned, self._x_scale_f, out=out[:self.n_f])
        if self.n_s:
            out[self.n_f] = float(self._s_value) / self.x_scale[self.n_f]
        return out

    def unpack(self, x: PETSc.Vec) -> bool:
        """Set fields and s from the dimensionless Newton vector; False if chi, a or Lambda <= 0
        anywhere (collective)."""
        xa = x.array_r
        fields = np.multiply(xa[:self.n_f], self._x_scale_f, out=self._u_owned)
        bad = not fields[self._positive].min(initial=np.inf) > 0.0
        if self.size > 1:
            compat.scatter_forward(self.forms.u)
            s = xa[self.n_f] * self.x_scale[self.n_f] if self.n_s else None
            if self.has_s:
                self._s_value[()] = self.comm.bcast(s, root=self.owner)
            bad = self.comm.allreduce(bad, op=MPI.LOR)
        elif self.has_s:
            self._s_value[()] = xa[self.n_f] * self.x_scale[self.n_f]
        return not bad

    # --- the state, in physical units: the owned field entries, then s on the last rank -----
    def set_iterate(self, state: np.ndarray):
        """forms.u and forms.s <- state (the Newton iterate; collective)."""
        self._load(state, self._u_values, self.forms.u, self._s_value)

    def set_base(self, state: np.ndarray):
        """forms.u_n and forms.s_n <- state (the base of the step; collective)."""
        self._load(state, self._un_values, self.forms.u_n, self._s_n_value)

    def _load(self, state, values, function, s_storage):
        values[:self.n_f] = state[:self.n_f]
        s = state[self.n_f] if self.n_s else None
        if self.size > 1:
            compat.scatter_forward(function)
            if self.has_s:
                s = self.comm.bcast(s, root=self.owner)
        if self.has_s:
            s_storage[()] = s

    def set_step(self, h: float):
        """forms.dt <- the h of the step's equation (u - base)/h = f(u)."""
        self._dt_value[()] = h

    def iterate(self) -> np.ndarray:
        """The Newton iterate forms.u, forms.s in the state layout (a copy)."""
        out = np.empty(self.n_loc)
        out[:self.n_f] = self._u_owned
        if self.n_s:
            out[self.n_f] = float(self._s_value)
        return out

    def stress(self) -> float:
        """s of the Newton iterate (every rank)."""
        return float(self._s_value)

    def fields(self) -> np.ndarray:
        """The local array of forms.u (owned entries, then ghosts; a view: copy to keep)."""
        return self._u_values

    def base_fields(self) -> np.ndarray:
        """The local array of forms.u_n (a view)."""
        return self._un_values

    def rate(self, state: np.ndarray) -> np.ndarray:
        """du/dt = f(u) at state: minus the residual of (u - base)/h - f(u) with base = u and
        h = 1, unscaled (collective)."""
        self.set_iterate(state)
        self.set_base(state)
        self.set_step(1.0)
        self.pack(out=self.x.array)
        self.residual(None, self.x, self.r)
        rate = -self.r.array_r * self.x_scale
        return rate if self._periodic is None else self._periodic.copy_masters(rate)

    def periodic(self, state: np.ndarray) -> np.ndarray:
        """state with each periodic slave set to its master (state itself for free ends;
        collective)."""
        return state if self._periodic is None else self._periodic.copy_masters(state)

    def _sum(self, local: float) -> float:
        return local if self.size == 1 else self.comm.allreduce(local, op=MPI.SUM)

    def _mean(self) -> float:
        return self._sum(compat.assemble_scalar_local(self.G_c)) / self.forms.volume

    # --- SNES callbacks ------------------------------------------------------------------------
    def residual(self, snes, x, r):
        ok = self.unpack(x)
        if not ok:
            r.set(np.inf)
            return
        if self._newton is not None and self._verdict == self._newton.CONVERGED:
            # the update just applied passed the NewtonTest:
            r.set(0.0)       # SNES stops now and never reads this residual
            return
        compat.assemble_vector_into(self.b_F, self.F_c)
        dt = float(self._dt_value)
        b = self.b_F if self._periodic is None else self._periodic.vector(self.b_F, dt)
        row_scale = self._row_scale_for(dt)
        ra = r.array
        np.multiply(self._row_scale_f, b.array_r[:self.n_f], out=ra[:self.n_f])
        if self._driven is not None:
            d = self._driven
            ra[d] = (self._u_owned[d] - self._un_values[d]
                     - float(self._dt_value) * self._driven_rate) / self._x_scale_f[d]
        if self.has_s:
            mean = self._mean()
            if self.n_s:
                ra[self.n_f] = row_scale[self.n_f] * self.forms.s_residual(
                    mean, float(self._s_value))

    def _row_scale_for(self, dt: float) -> np.ndarray:
        """dt * r_unit (kept while dt stays the same)."""
        if dt != self._row_scale_dt:
            np.multiply(dt, self.r_unit, out=self._row_scale)
            self._row_scale_dt = dt
        return self._row_scale

    def jacobian(self, snes, x, J, P):
        if self._jacobian_mode == "kept":
            return                           # M is I - h K for this h already (see solve)
        self.unpack(x)
        dt = float(self._dt_value)
        _, _, av = self._field_matrix(dt).getValuesCSR()
        self._row_scale_for(dt)
        row_scale = self._row_scale_f
        vals = self._vals
        vals[self._pos_ff] = row_scale[self._rows_of_entry] * av * self._ff_col_scale
        if self.has_s:
            sc = self.forms.scales.s
            compat.assemble_vector_into(self.b_F_ds, self.F_ds_c)
            vals[self._pos_fs] = row_scale * self.b_F_ds.array_r[:self.n_f] * sc
            compat.assemble_vector_into(self.b_G_du, self.G_du_c)
            mean = self._mean()
            k = self.forms.ds_rate_dmean(mean) / self.forms.volume
            row_local = -k * self.b_G_du.array_r[:self.n_f]
            gathered = [row_local] if self.size == 1 else self.comm.gather(row_local,
                                                                            root=self.owner)
            G_ds = self._sum(compat.assemble_scalar_local(self.G_ds_c))
            if self.n_s:
                row = np.concatenate(gathered)
                col_scale = self._global_col_scale
                J_ss = 1.0 / dt - k * G_ds
                srow = np.concatenate([row * col_scale, [J_ss * sc]]) * dt / sc
                vals[len(vals) - self.N:] = srow
        if self._fixed_entries is not None:
            vals[self._fixed_entries] = self._identity[self._fixed_entries]
        np.divide(np.subtract(self._identity, vals, out=self._K), dt, out=self._K)
        self._K_h, self._K_valid = dt, True      # keep K = (I - J)/h for later steps
        self.jacobian_evaluations += 1
        if self._jacobian_mode == "fresh":
            self._jacobian_mode = "kept"
        self._set_matrix_values(vals)

    def _set_matrix_values(self, vals):
        self.matrix_updates += 1
        self.M.setValuesCSR(self._ai, self._aj, vals)
        self.M.assemble()
        if self._schur is not None:
            self._schur.update(vals)

    def _matrix_for_kept_jacobian(self, h: float):
        """M <- T - h K (no assembly; T the h-independent part, _identity); a no-op when M
        already is that matrix."""
        if h != self._K_h:
            self._vals[:] = self._identity - h * self._K
            self._K_h = h
            self._set_matrix_values(self._vals)

    def jacobian_state(self, dof_keys: np.ndarray, n_keys: int) -> dict:
        """The kept Jacobian (checkpoint/restart: a resumed run continues with the same one):
        K's CSR values keyed by (row, column) in a partition-independent numbering of the
        unknowns, key = row * (n_keys + 1) + column, so that another partition can find its
        entries (fem_gouge.checkpoint.Distributed; collective).  dof_keys: the key in
        [0, n_keys) of each owned field unknown (BandProblem: input node * bs + component;
        ElasticLayerProblem: per dof, input node or cell and component); s has the key
        n_keys."""
        from .checkpoint import Distributed
        N_f = self.N_f
        # the key of every global field unknown: the owned ranges of the ranks are consecutive
        # in rank order (the s row couples to all of them)
        dof_keys = np.asarray(dof_keys, dtype=np.int64)
        key_of = dof_keys if self.size == 1 else np.concatenate(self.comm.allgather(dof_keys))

        def key(g):
            out = np.full(g.shape, n_keys, dtype=np.int64)
            f = g < N_f
            out[f] = key_of[g[f]]
            return out

        ai = np.asarray(self._ai, dtype=np.int64)
        rows = np.arange(len(ai) - 1, dtype=np.int64)
        rows = np.where(rows < self.n_f, rows + self.f0, N_f)
        pairs = key(np.repeat(rows, np.diff(ai))) * (n_keys + 1) \
            + key(np.asarray(self._aj, dtype=np.int64))
        return {"jacobian_K": Distributed(pairs, self._K.copy()),
                "jacobian_h": np.nan if self._K_h is None else self._K_h,
                "jacobian_valid": self._K_valid}

    def restore_jacobian_state(self, data: dict):
        """From jacobian_state(), jacobian_K given in this rank's CSR layout."""
        self._K[:] = data["jacobian_K"]
        self._K_valid = bool(data["jacobian_valid"])
        self._K_h = None
        if self._K_valid:
            self._matrix_for_kept_jacobian(float(data["jacobian_h"]))

    _count = 0

    def _make_snes(self):
        """SNES newtonls + line search, KSP preonly + LU (PETSc's on one rank, MUMPS on several)
        or, for 'krylov', the solver of _krylov_options.  Options prefix fem_gouge_band<N>_, so
        PETSc command-line options can still adjust one solver.  The options this solver puts
        in PETSc's database leave it again: at once after setFromOptions, or, for 'krylov'
        (whose field-split sub-solvers read theirs when the preconditioner is first set up),
        when the solver is collected; the database holds at most 512, which a process making
        many solvers (fem_gouge.batch) would otherwise fill."""
        BorderedSolver._count += 1
        prefix = f"fem_gouge_band{BorderedSolver._count}_"
        o = self.options
        opts = PETSc.Options()
        ours = [prefix + "snes_linesearch_type"]
        opts[ours[0]] = "basic"
        snes = PETSc.SNES().create(self.comm)
        snes.setOptionsPrefix(prefix)
        snes.setFunction(self.residual, self.r)
        snes.setJacobian(self.jacobian, self.M, self.M)
        snes.setType("newtonls")
        snes.setTolerances(rtol=o.rtol, atol=o.atol, stol=0.0, max_it=o.max_it)
        ksp = snes.getKSP()
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu")
        # one rank: PETSc's own sparse LU, nested-dissection ordering (the dense s row/column is
        # a separator, eliminated last); it factors this small banded system several times
        # faster than MUMPS, whose per-call overhead dominates (disorder-limited: 19.5 s
        # instead of 31 s).  MUMPS on several ranks.
        if self.size == 1:
            pc.setFactorSolverType("petsc")
            pc.setFactorOrdering("nd")
        else:
            pc.setFactorSolverType("mumps")
        if o.linear_solver == "krylov":      # replaces the LU set above (options database wins)
            for key, value in self._krylov_options().items():
                opts[prefix + key] = value
                ours.append(prefix + key)
            splits = self.index_sets()
            if splits:
                pc.setType("fieldsplit")
                pc.setFieldSplitIS(*splits.items())
            if not self.has_s and splits:
                self._schur = _EllipticSchur(self, splits["rest"], splits["w"])
        snes.setFromOptions()
        if self._schur is not None:
            pc.setFieldSplitSchurPreType(PETSc.PC.SchurPreType.USER, self._schur.S)
        if o.linear_solver == "krylov":
            weakref.finalize(self, _forget_options, ours)
        else:
            _forget_options(ours)
        snes.setLineSearchPreCheck(self._positivity_precheck)
        snes.setErrorIfNotConverged(False)
        return snes

    def _krylov_options(self) -> dict:
        """PETSc options (without prefix) of the 'krylov' linear solver (the splits of
        index_sets): FGMRES, PCFIELDSPLIT Schur over (fields 'f', stress 's') with BoomerAMG on
        the field block; over ('rest', elliptic block 'w'), PCFIELDSPLIT Schur (full
        factorisation) with additive Schwarz + ILU(0) on the rest and BoomerAMG on the Schur
        complement's preconditioning matrix S_p of _EllipticSchur; without a split BoomerAMG on
        the whole matrix."""
        amg = {"pc_type": "hypre", "pc_hypre_type": "boomeramg"}
        base = {"ksp_type": "fgmres", "ksp_gmres_restart": "100", "ksp_rtol": str(KRYLOV_RTOL),
                "ksp_atol": str(1e-3 * self.options.atol), "ksp_max_it": "1000"}
        if self.has_s:
            split = {"pc_type": "fieldsplit", "pc_fieldsplit_type": "schur",
                     "pc_fieldsplit_schur_fact_type": "full",
                     "pc_fieldsplit_schur_precondition": "selfp",
                     "fieldsplit_f_ksp_type": "preonly",
                     "fieldsplit_s_ksp_type": "gmres", "fieldsplit_s_ksp_max_it": "1",
                     "fieldsplit_s_pc_type": "jacobi"}
            split.update({"fieldsplit_f_" + k: v for k, v in amg.items()})
            return {**base, **split}
        if self._elliptic is None:
            return {**base, **amg}
        split = dict(ELASTIC_SPLIT)
        split.update({"fieldsplit_w_" + k: v for k, v in amg.items()})
        return {**base, **split}

    def _positivity_precheck(self, x, y):
        """Halve the Newton step (PETSc: x_new = x - lambda y) until chi, a (and Lambda) > 0
        everywhere."""
        lam = positive_fraction(x.array_r[self._positive], -y.array_r[self._positive])
        if self.size > 1:
            lam = self.comm.allreduce(lam, op=MPI.MIN)
        if lam < 1.0:
            y.scale(lam)
        if self._newton is not None:        # the NewtonTest, on the update about to be applied
            self._newton_it += 1
            dy = np.multiply(y.array_r, self.x_scale, out=self._dy)
            self._verdict = self._newton.check(
                self._newton_it, dy if self._update_order is None else dy[self._update_order])

    # --- one step ------------------------------------------------------------------------------
    def solve(self, newton=None, jacobian: str = "every"):
        """Newton from the current content of forms.u / forms.s (the initial guess), with
        forms.dt the step's h.  newton: a fem_gouge.stepping.NewtonTest deciding convergence on
        the updates; None: plain Newton to NewtonOptions rtol/atol.  jacobian: 'kept' (from an
        earlier solve, for this h), 'fresh' (at the guess, then kept) or 'every' (at every
        iteration).  Returns (converged, iterations, reason text)."""
        if jacobian not in ("kept", "fresh", "every"):
            raise ValueError(f"jacobian = {jacobian!r}: expected 'kept', 'fresh' or 'every'")
        self.pack(out=self.x.array)
        self._newton, self._newton_it, self._verdict = newton, 0, None
        self._set_convergence_test(newton)
        if jacobian == "kept" and not self._K_valid:
            jacobian = "fresh"
        self._jacobian_mode = jacobian
        if jacobian == "kept":
            self._matrix_for_kept_jacobian(float(self._dt_value))
        try:
            self.snes.solve(None, self.x)
        except PETSc.Error as exc:
            return False, 0, f"PETSc error in SNES: {exc}"
        finally:        # the test and its verdict belong to this solve only: a later residual
            self._newton, self._verdict = None, None     # evaluation must assemble
        its = self.snes.getIterationNumber()
        self.total_its += its
        self.total_linear += self.snes.getLinearSolveIterations()
        reason = self.snes.getConvergedReason()
        self.unpack(self.x)
        if reason <= 0:
            return False, its, f"Newton did not converge (SNES reason {_reason_name(reason)})"
        return True, its, ""

    def _set_convergence_test(self, newton):
        """The SNES convergence test and max_it for `newton` (set only when they change)."""
        test = ("default", self.options.max_it) if newton is None else ("newton", newton.max_it)
        if test != self._convergence_test:
            self.snes.setConvergenceTest("default" if newton is None else self._newton_converged)
            self.snes.setTolerances(max_it=test[1])
            self._convergence_test = test

    def _newton_converged(self, snes, it, norms):
        """SNES convergence test: the NewtonTest on the update (in physical units)."""
        if not math.isfinite(norms[2]):      # the residual norm
            return _REASON.DIVERGED_FNORM_NAN
        if it == 0:
            return _REASON.ITERATING
        verdict = self._verdict              # decided in the pre-check on this iteration's update
        if verdict == self._newton.CONVERGED:
            return _REASON.CONVERGED_SNORM_RELATIVE
        if verdict == self._newton.DIVERGED:
            return _REASON.DIVERGED_MAX_IT
        return _REASON.ITERATING

    def index_sets(self) -> dict:
        """The PCFIELDSPLIT splits of 'krylov' (name -> PETSc IS of the Newton vector, in split
        order): with a global stress ('f': the fields, 's': s, empty on all but the last rank);
        with an elliptic block ('rest': every other unknown, 'w': the block; the rest first, so
        that the Schur complement is the one on w); otherwise none (empty dict)."""
        if self.has_s:
            return {"f": PETSc.IS().createStride(self.n_f, first=self.f0, step=1,
                                                 comm=self.comm),
                    "s": PETSc.IS().createStride(self.n_s, first=self.N_f, step=1,
                                                 comm=self.comm)}
        if self._elliptic is None:
            return {}
        w = np.zeros(self.n_f, dtype=bool)
        w[self._elliptic] = True
        return {name: PETSc.IS().createGeneral((np.flatnonzero(rows) + self.f0).astype(
                    PETSc.IntType), comm=self.comm) for name, rows in (("rest", ~w), ("w", w))}

    # --- testing helpers -----------------------------------------------------------------------
    def evaluate(self, x_local: np.ndarray):
        """(residual, Jacobian as a dense global array on every rank) at x (dimensionless)."""
        self.x.array[:] = x_local
        self._jacobian_mode = "every"
        self.residual(self.snes, self.x, self.r)
        self.jacobian(self.snes, self.x, self.M, self.M)
        r = np.concatenate(self.comm.allgather(self.r.array_r.copy()))
        rows = []
        rs, re = self.M.getOwnershipRange()
        for i in range(rs, re):
            cols, vals = self.M.getRow(i)
            d = np.zeros(self.N)
            d[cols] = vals
            rows.append(d)
        J = np.concatenate(self.comm.allgather(np.array(rows).reshape(-1, self.N)))
        return r, J


class _EllipticSchur:
    """The preconditioning matrix of the Schur complement on the elliptic block w of the
    'krylov' split ('rest', 'w'):  S_p = A_ww - A_wr B^-1 A_rw,  B^-1 the inverse of the
    diagonal blocks of A_rr over the layout's flux_blocks (the unknowns through which the w rows
    see the rest: the elastic layer's gamma_pl per cell, tau = G (grad w - gamma_pl)), zero on
    every other row of the rest (A_wr is zero in every other column).  So S_p is the elastic
    operator softened by the plastic tangent of each cell at frozen chi and a, which BoomerAMG
    then takes.  PETSc's own 'selfp' (B = the diagonal of A_rr) drops the coupling of the two
    components of gamma_pl: in a band (weak-spot scene, W = 2 L, strains 0.18 and 0.19, steps of
    1e-3) it needed 19-22 Krylov iterations per Newton iteration instead of 7.8-7.9.
    Recomputed from M's values at every change of M (_set_matrix_values)."""

    def __init__(self, solver, rest: PETSc.IS, w: PETSc.IS):
        comm = solver.comm
        self._rest, self._w = rest, w
        rest_rows = rest.getIndices() - solver.f0          # local rows of M, ascending
        n_rest = len(rest_rows)
        r0 = (comm.exscan(n_rest) or 0) if comm.size > 1 else 0
        blocks = np.asarray(solver._flux_blocks, dtype=np.int64)   # local rows of M
        k = blocks.shape[1]
        # the blocks' entries in M's CSR values, (n, k*k): i-major
        self._pos = solver._positions(np.repeat(blocks, k, axis=1),
                                      np.tile(blocks + solver.f0, (1, k)),
                                      "a flux block's entries are")
        self._k = k
        # B^-1 in the rest split's numbering (rows of a block: k entries each, others none)
        where = np.full(solver.n_f, -1, dtype=np.int64)
        where[rest_rows] = np.arange(n_rest)
        local = where[blocks]                                        # (n, k) rest positions
        if np.any(local < 0):
            raise RuntimeError("a flux block has unknowns outside the rest split")
        counts = np.zeros(n_rest, dtype=np.int64)
        counts[local.ravel()] = k
        bi = np.concatenate([[0], np.cumsum(counts)])
        bj = np.empty(bi[-1], dtype=np.int64)
        self._slot = (bi[local][:, :, None] + np.arange(k)).reshape(len(blocks), k * k)
        bj[self._slot] = np.tile(local, (1, k)) + r0
        self._bi, self._bj = bi.astype(PETSc.IntType), bj.astype(PETSc.IntType)
        self._bv = np.zeros(bi[-1])
        self.B = PETSc.Mat().createAIJ(((n_rest, rest.getSize()),) * 2, comm=comm)
        self.B.setPreallocationCSR((self._bi, self._bj))
        self.B.setOption(PETSc.Mat.Option.NO_OFF_PROC_ENTRIES, True)
        self.B.assemble()
        self._M = solver.M
        self._A_wr = self._A_rw = self._A_ww = self._T = None
        self.S = None
        self._assemble()            # the sparsity (B = 0 until M has values)

    def update(self, vals):
        """S_p from the bordered matrix M, whose CSR values are vals (after M.assemble())."""
        k = self._k
        blk = vals[self._pos].reshape(-1, k, k)
        self._bv[self._slot] = np.linalg.inv(blk).reshape(len(blk), k * k)
        self.B.setValuesCSR(self._bi, self._bj, self._bv)
        self.B.assemble()
        self._assemble()

    def _assemble(self):
        M, w, rest = self._M, self._w, self._rest
        self._A_wr = M.createSubMatrix(w, rest, submat=self._A_wr)
        self._A_rw = M.createSubMatrix(rest, w, submat=self._A_rw)
        self._A_ww = M.createSubMatrix(w, w, submat=self._A_ww)
        self._T = self._A_wr.matMatMult(self.B, self._A_rw, result=self._T)
        if self.S is None:
            self.S = self._A_ww.duplicate(copy=True)
            self.S.axpy(-1.0, self._T, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        else:
            self.S.zeroEntries()
            self.S.axpy(1.0, self._A_ww, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
            self.S.axpy(-1.0, self._T, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)


def _cut_layout(A: PETSc.Mat, pattern) -> PETSc.Mat:
    """A copy of A whose layout is cut from A's preallocated one (dolfinx's: every component of
    V against every other, in each cell and each pair of cells across a facet) to the nonzeros
    of the compiled bilinear form `pattern` (A is destroyed).  Assembled with zeros ignored,
    MatAssemblyEnd leaves the slots never set unused; the copy holds only those used.  Zeros
    stay ignored (the Jacobian's structural zeros cost no insertion), and so do values outside
    the layout: there the Jacobian is zero times a coefficient, which is not 0 only where the
    coefficient is not finite (a NaN at a state such as u = 0 before the first set_state;
    inside the layout a NaN still fails the linear solve, and the step)."""
    A.setOption(PETSc.Mat.Option.IGNORE_ZERO_ENTRIES, True)
    compat.assemble_matrix_into(A, pattern)
    cut = A.duplicate()
    A.destroy()
    cut.setOption(PETSc.Mat.Option.IGNORE_ZERO_ENTRIES, True)
    cut.setOption(PETSc.Mat.Option.NEW_NONZERO_LOCATIONS, False)
    return cut


def _reason_name(reason: int) -> str:
    names = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if isinstance(v, int)}
    return f"{names.get(reason, '?')} = {reason}"


def _forget_options(names):
    """Remove these entries from PETSc's options database (those that are there)."""
    opts = PETSc.Options()
    for name in names:
        if opts.hasName(name):
            opts.delValue(name)
