"""The 1-D shear band problem (Sec. IX): chi(y, t), a(y, t) on [-L, L] and the uniform stress
s(t); with kind = 'layer' the same equations on the 2-D layer [0, W] x [-L, L].

    scn = scenario.load("disorder-limited")
    prob = BandProblem(scn)                       # comm=MPI.COMM_WORLD
    stepper = AdaptiveStepper(prob, scn.stepper_options())
    stepper.run(scn.loading.end_strain / scn.loading.gdot)
    prob.series_row(), prob.profile()

BandProblem implements the stepping protocol (fem_gouge.problem.Problem).  Its parts: the mesh
(fem_gouge.mesh), the forms (fem_gouge.forms: dimension independent), the Newton solver
(fem_gouge.solver.BorderedSolver, which alone maps the state to the forms and to the Newton
vector) and the outputs (fem_gouge.band_outputs: series, profiles, fields, energy).  The state
layout: the locally owned field entries (chi, and a, Lambda, mu where they are unknowns,
interleaved per node: forms.components), then s on the last rank only.  On a 2-D layer the
initial chi carries the perturbation along x (fem_gouge.layer) and the series are taken along
the mid-line x = W/2.
"""
from __future__ import annotations

import numpy as np
from mpi4py import MPI

from . import compat, laws, problem
from . import layer as layer_mod
from . import mesh as mesh_mod
from .band_outputs import SERIES_COLUMNS, AcceptedStep, BandOutputs
from .forms import BandForms
from .solver import BorderedSolver


class BandProblem(problem.MeshOutputs):
    """The band (or layer) problem of a Scenario on its mesh (or on `mesh` if given); runtime:
    the parameters that enter the forms as Constants (fem_gouge.forms, RUNTIME_PARAMS), so
    that problems of other values of them reuse the compiled forms (fem_gouge.batch)."""

    series_columns = SERIES_COLUMNS

    def __init__(self, scn, comm=MPI.COMM_WORLD, mesh=None, runtime=()):
        self.scn, self.P, self.comm = scn, scn.params, comm
        self.mesh = mesh if mesh is not None else mesh_mod.from_options(
            comm, scn.mesh, layer=scn.dim == 2)
        self.L = scn.mesh.L
        self.forms = fm = BandForms(self.P, self.mesh, scn.loading.gdot, runtime=runtime)
        self.solver = BorderedSolver(fm, scn.solver.newton_options())
        self.bs = compat.block_size(fm.V)
        self.n_f = self.solver.n_f
        self.owns_s = bool(self.solver.n_s)
        self.outputs = BandOutputs(fm, self.solver.w, self.L)
        self.series_batch = self.outputs.batch
        self.rejections = {}
        self.t = 0.0
        self._trial = False                  # the Newton iterate is a successful trial state

        # initial state: eq:x_init (on a 2-D layer modulated along x), a = a0, s = s_init;
        # the transient closure's Lambda, mu from laws.stz_initial
        xy = compat.dof_coordinates(fm.V)[:compat.owned_nodes(fm.V)]
        ini = scn.initial
        fields = np.empty(self.n_f)
        fields[0::self.bs] = chi0 = ini.profile(xy[:, mesh_mod.y_axis(self.mesh)], self.L,
                                                layer_mod.modulation(ini, self.mesh, xy[:, 0]))
        if fm.evolve_a:
            fields[1::self.bs] = self.P.a0
        if fm.transient:
            i = self.bs - 2                      # Lambda, mu are the last two components
            fields[i::self.bs], fields[i + 1::self.bs] = laws.stz_initial(
                self.P, scn.loading.s_init, chi0, self.P.a0)
        self.set_state(fields, scn.loading.s_init)

    # --- the accepted state ------------------------------------------------------------------
    def set_state(self, fields: np.ndarray, s: float):
        """Make (fields, s) the accepted state: fields the owned entries of the state layout,
        s the stress (the same on every rank).  The outputs restart from it (collective)."""
        self._accept_state(np.append(fields[:self.n_f], [s] if self.owns_s else []))
        self.outputs.reset(self._stress, self._fields)

    def _accept_state(self, state: np.ndarray):
        """The accepted state <- state; the solver's iterate and base hold it."""
        self._state = np.array(state, dtype=float)
        self.solver.set_iterate(self._state)
        self.solver.set_base(self._state)
        self._fields = self.solver.fields().copy()    # with ghosts, for the outputs
        self._stress = self.solver.stress()
        self._trial = False

    def state(self) -> np.ndarray:
        return self._state.copy()

    @property
    def stress(self) -> float:
        return self._stress

    # --- stepping protocol --------------------------------------------------------------------
    def magnitude(self, u: np.ndarray) -> np.ndarray:
        """Error scale per entry (fem_gouge.problem.magnitudes)."""
        m = np.empty_like(u)
        n, bs = self.n_f, self.bs
        a = u[1:n:bs] if self.forms.evolve_a else 0.0
        stz = (u[bs - 2:n:bs], u[bs - 1:n:bs]) if self.forms.transient else None
        m[0:n:bs], m_a, m[n:], *m_stz = problem.magnitudes(self.P, u[0:n:bs], a, u[n:], stz)
        if self.forms.evolve_a:
            m[1:n:bs] = m_a
        if stz is not None:
            m[bs - 2:n:bs], m[bs - 1:n:bs] = m_stz
        return m

    def error_blocks(self) -> list:
        """Slices of state() for the stepper's block-wise RMS error norm: the chi entries, the a
        entries (when a evolves) and s (present on the last rank only; empty elsewhere)."""
        return [slice(k, self.n_f, self.bs) for k in range(self.bs)] \
            + [slice(self.n_f, self.n_f + (1 if self.owns_s else 0))]

    def rate(self) -> np.ndarray:
        """du/dt at the accepted state."""
        self._trial = False
        return self.solver.rate(self._state)

    def try_step(self, t: float, h: float, base=None, guess=None, newton=None,
                 jacobian: str = "every"):
        """Solve (u - base)/h = f(u) by Newton from guess (None: the accepted state; base None:
        the accepted state, i.e. a backward Euler step of length h); see fem_gouge.stepping."""
        sol = self.solver
        sol.set_base(self._state if base is None else base)
        sol.set_iterate(self._state if guess is None else guess)
        sol.set_step(h)
        ok, its, reason = sol.solve(newton, jacobian)
        if ok:
            reason = self._check_trial()
            ok = reason == ""
        self._trial = ok
        if not ok:
            key = reason.split(" (")[0]
            self.rejections[key] = self.rejections.get(key, 0) + 1
            sol.set_iterate(self._state)
        return ok, its, reason

    def _check_trial(self) -> str:
        """'' if the trial state is admissible, else why not (fem_gouge.problem; collective)."""
        u, n, bs = self.solver.fields(), self.n_f, self.bs
        evolve_a = self.forms.evolve_a
        transient = self.forms.transient
        flags = problem.violations(u[0:n:bs], u[1:n:bs] if evolve_a else None,
                                   self._state[1:n:bs] if evolve_a else None,
                                   finite=np.isfinite(self.solver.stress())
                                   and (not transient or np.isfinite(u[bs - 1:n:bs].sum())),
                                   Lam=u[bs - 2:n:bs] if transient else None)
        if self.comm.size > 1:
            local = np.array(flags, dtype=np.int32)
            flags = np.empty_like(local)
            self.comm.Allreduce(local, flags, op=MPI.MAX)
        return problem.reason(flags)

    def trial_state(self) -> np.ndarray:
        return self.solver.iterate()

    def accept(self, dt: float):
        """Make the trial state the accepted one; its outputs are computed with the next batch
        (fem_gouge.band_outputs)."""
        if not self._trial:
            raise RuntimeError("accept() without a successful try_step()")
        sol = self.solver
        self._state = sol.iterate()
        self._fields = sol.fields().copy()
        self._stress = sol.stress()
        self._trial = False
        self.t += dt
        self.outputs.add(AcceptedStep(dt, compat.constant_value(self.forms.dt), self._stress,
                                      self._fields, sol.base_fields().copy()))

    # outputs: problem.MeshOutputs, from self.outputs

    # --- checkpoint/restart -------------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """The accepted state on this rank, keyed by the mesh's input node numbering
        (fem_gouge.checkpoint.Distributed: node * bs + component, the stress N_f), so that a
        run on any number of ranks can continue it: "state" in the layout of state() (the
        stepper's D has it), the outputs' plastic strain and energy, the kept Jacobian
        (BorderedSolver.jacobian_state) and the global scalars (collective)."""
        from .checkpoint import Distributed
        node = compat.p1_original_node_indices(self.forms.V)
        owned = node[:self.n_f // self.bs]
        keys = (owned[:, None] * self.bs + np.arange(self.bs)).ravel()
        jacobian = self.solver.jacobian_state(keys, self.solver.N_f)
        keys = np.append(keys, np.full(int(self.owns_s), self.solver.N_f))
        return {"state": Distributed(keys, self.state()), "t": self.t,
                **self.outputs.checkpoint_state(node), **jacobian}

    def restore_state(self, data: dict):
        """Continue from checkpoint_state() of a run on the same mesh, its Distributed entries
        given at this rank's keys (fem_gouge.checkpoint.restore maps them to this partition)."""
        self._accept_state(np.asarray(data["state"], dtype=float))
        self.t = float(data["t"])
        self.solver.restore_jacobian_state(data)
        self.outputs.restore_state(data, self._stress, self._fields)

    def stats(self) -> dict:
        sol = self.solver
        return dict(snes_iterations=sol.total_its, linear_solves=sol.total_linear,
                    jacobian_evaluations=sol.jacobian_evaluations,
                    matrix_updates=sol.matrix_updates,
                    cells=compat.num_cells_global(self.mesh),
                    nodes=compat.global_nodes(self.forms.V), dofs=sol.N,
                    rejections=dict(self.rejections))
