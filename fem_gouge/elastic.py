"""The elastic layer (kind = 'elastic-layer'): antiplane shear of the 2-D layer [0, W] x [-L, L]
with the stress a field, tau = G (grad w - gamma_pl), in quasi-static equilibrium div tau = 0,
driven by w = +-(L s_init/G + V t) on y = +-L (V = gdot L), traction-free at x = 0 and W or
periodic in x ([mesh] ends; fem_gouge.periodic) (docs/layer.md "Elastic layers"; the forms:
fem_gouge.forms.ElasticForms).

    prob = ElasticLayerProblem(scn)               # comm=MPI.COMM_WORLD
    AdaptiveStepper(prob, scn.stepper_options()).run(scn.loading.end_strain / scn.loading.gdot)
    prob.series_row(), prob.profile()

The state (what the stepper sees) is the owned dofs of each component, one after the other:
w, gamma (2 per cell), chi and, when it evolves, a.  w is algebraic (no error control: its
error is that of gamma); the error blocks are gamma, chi and a.  The solver is the band's
(fem_gouge.solver.BorderedSolver) without a global unknown: the forms' RowLayout marks the
interior w rows algebraic and the boundary ones driven.  A checkpoint keys each entry by the
mesh's input index of its node (w, chi, a) or cell (gamma) and its component
(checkpoint_state), so that a run resumes on any number of ranks.

Outputs: the band's series columns (stress = the domain mean of tau_y, which equilibrium makes
the mean traction on y = +-L; the point values along the mid-line x = W/2 from nodal fields)
plus elastic_energy (int |tau|^2/(2G) dA / |Omega|), boundary_work (int stress gdot dt, the
work of the boundary tractions per unit volume; elastic_energy - its initial value +
plastic_work = boundary_work up to the time-integration error), tip (MidPlane.tip: how far
the band reaches along y = 0 from the perturbation's centre x_c) and integral_band_width
(2 L <gdot_pl>^2 / <gdot_pl^2>, the means over the layer: fem_gouge.widths.integral_width).
The nodal fields gdot_pl, |tau| and tau are the vertex-rule averages of their cell values
around each node (at a node where every cell has the same tau, exactly the law there).
"""
from __future__ import annotations

import numpy as np
import ufl
from mpi4py import MPI

from . import compat, laws, problem
from . import layer as layer_mod
from . import mesh as mesh_mod
from .band_outputs import MidLine, SERIES_COLUMNS as BAND_COLUMNS, line_columns
from .energy import BAND_INTEGRATED, DIFFUSION, EnergyBudget, diffusion_rate, local_rates
from .forms import ElasticForms
from .solver import BorderedSolver
from .widths import integral_width, level_set_reach

SERIES_COLUMNS = BAND_COLUMNS + ("elastic_energy", "boundary_work", "tip", "integral_band_width")
OUTPUT_FIELDS = ("chi", "a", "gdot_pl", "plastic_strain", "Lambda", "tau_norm", "tau")
PROFILE_FIELDS = ("chi", "a", "gdot_pl", "plastic_strain", "Lambda", "tau_norm")
KEY_TAGS = ("w", "gamma_x", "gamma_y", "chi", "a")   # the component part of a checkpoint key
BOUNDARY = "boundary_"        # prefix of the boundary work's budget in a checkpoint


class ElasticLayerProblem(problem.MeshOutputs):
    """The elastic-layer problem of a Scenario (fem_gouge.problem.Problem)."""

    series_columns = SERIES_COLUMNS
    series_batch = 1

    def __init__(self, scn, comm=MPI.COMM_WORLD, mesh=None):
        self.scn, self.P, self.comm = scn, scn.params, comm
        self.mesh = mesh if mesh is not None else mesh_mod.from_options(comm, scn.mesh,
                                                                         layer=True)
        self.L = scn.mesh.L
        periodic = scn.mesh.ends == "periodic"
        self.forms = fm = ElasticForms(self.P, self.mesh, scn.loading.gdot, self.L,
                                       ends=scn.mesh.ends)
        self.n = fm.n_owned
        # the state layout: each component's owned dofs of V in turn
        owned = [fm.owned(c) for c in fm.components]
        self._perm = np.concatenate(owned)
        self.solver = BorderedSolver(fm, scn.solver.newton_options(), update_order=self._perm)
        bounds = np.cumsum([0] + [len(o) for o in owned])
        self.blocks = dict(zip(fm.components, (slice(b0, b1) for b0, b1 in
                                               zip(bounds[:-1], bounds[1:]))))
        x0, x1 = layer_mod.x_extent(self.mesh)
        self.outputs = ElasticOutputs(fm, self.L, x0 + layer_mod.center(scn.initial, x1 - x0),
                                      x1 - x0 if periodic else None)
        self.rejections = {}
        self.t = 0.0
        self._trial = False

        # initial state: w = y s_init/G (uniform stress s_init), gamma = 0, chi of eq:x_init
        # (modulated along x as on the thin layer, periodically for periodic ends), a = a0
        ini, P = scn.initial, self.P
        state = np.zeros(self.n)
        Vw = fm.sub["w"][0]
        y_w = compat.dof_coordinates(Vw)[:compat.owned_nodes(Vw), 1]
        state[self.blocks["w"]] = y_w * scn.loading.s_init / P.G
        xy = compat.dof_coordinates(fm.Q)[:compat.owned_nodes(fm.Q)]
        state[self.blocks["chi"]] = ini.profile(
            xy[:, 1], self.L, layer_mod.modulation(ini, self.mesh, xy[:, 0], periodic))
        if fm.evolve_a:
            state[self.blocks["a"]] = P.a0
        # periodic ends: the slaves exactly their masters (the modulation is periodic to
        # round-off)
        self.set_state(self._from_solver(self.solver.periodic(self._to_solver(state))))

    # --- layouts: the state (components in turn) <-> the solver's (the dofs of V) -------------
    def _to_solver(self, state: np.ndarray) -> np.ndarray:
        out = np.empty(self.n)
        out[self._perm] = state
        return out

    def _from_solver(self, values: np.ndarray) -> np.ndarray:
        return values[self._perm]

    # --- the accepted state ------------------------------------------------------------------
    def set_state(self, state: np.ndarray):
        """Make `state` (this problem's layout) the accepted state; the outputs restart from it
        (collective)."""
        self._accept_state(state)
        self.outputs.reset()

    def _accept_state(self, state):
        self._state = np.array(state, dtype=float)
        v = self._to_solver(self._state)
        self.solver.set_iterate(v)
        self.solver.set_base(v)
        self._trial = False

    def state(self) -> np.ndarray:
        return self._state.copy()

    @property
    def stress(self) -> float:
        """The mean shear stress tau_y (the mean traction on y = +-L) of the accepted state."""
        return self.outputs.stress()

    # --- stepping protocol --------------------------------------------------------------------
    def magnitude(self, u: np.ndarray) -> np.ndarray:
        """Error scales (fem_gouge.problem.magnitudes): chi^2, |a|; each gamma component by
        max(|gamma|, s0/G) (below the yield strain s0/G an error d gamma is a stress error
        G d gamma measured against s0; past it, relative, as the plastic strain accumulates);
        w by L s0/G (not in the error norm: w is algebraic)."""
        P, b = self.P, self.blocks
        m = np.empty_like(u)
        m[b["w"]] = self.L * P.s0 / P.G
        m[b["gamma"]] = np.maximum(np.abs(u[b["gamma"]]), P.s0 / P.G)
        a = u[b["a"]] if self.forms.evolve_a else 0.0
        m[b["chi"]], m_a, _ = problem.magnitudes(P, u[b["chi"]], a, 0.0)
        if self.forms.evolve_a:
            m[b["a"]] = m_a
        return m

    def error_blocks(self) -> list:
        """gamma, chi and (when it evolves) a; w is algebraic."""
        return [self.blocks[c] for c in self.forms.components if c != "w"]

    def rate(self) -> np.ndarray:
        """du/dt at the accepted state (w: the driven rate on y = +-L, 0 inside)."""
        self._trial = False
        rate = self._from_solver(self.solver.rate(self._to_solver(self._state)))
        rate[self.blocks["w"]] = self._w_rate()
        return rate

    def _w_rate(self) -> np.ndarray:
        out = np.zeros(self.n)
        layout = self.forms.row_layout()
        out[layout.driven] = layout.driven_rate
        return self._from_solver(out)[self.blocks["w"]]

    def try_step(self, t: float, h: float, base=None, guess=None, newton=None,
                 jacobian: str = "every"):
        """As fem_gouge.band.BandProblem.try_step, states in this problem's layout."""
        sol = self.solver
        sol.set_base(self._to_solver(self._state if base is None else base))
        sol.set_iterate(self._to_solver(self._state if guess is None else guess))
        sol.set_step(h)
        ok, its, reason = sol.solve(newton, jacobian)
        if ok:
            reason = self._check_trial()
            ok = reason == ""
        self._trial = ok
        if not ok:
            key = reason.split(" (")[0]
            self.rejections[key] = self.rejections.get(key, 0) + 1
            sol.set_iterate(self._to_solver(self._state))
        return ok, its, reason

    def _check_trial(self) -> str:
        u, b = self.trial_state(), self.blocks
        evolve_a = self.forms.evolve_a
        flags = problem.violations(u[b["chi"]], u[b["a"]] if evolve_a else None,
                                   self._state[b["a"]] if evolve_a else None,
                                   finite=bool(np.isfinite(u).all()))
        if self.comm.size > 1:
            local = np.array(flags, dtype=np.int32)
            flags = np.empty_like(local)
            self.comm.Allreduce(local, flags, op=MPI.MAX)
        return problem.reason(flags)

    def trial_state(self) -> np.ndarray:
        return self._from_solver(self.solver.iterate())

    def accept(self, dt: float):
        """Make the trial state the accepted one and compute its outputs (the forms hold it,
        its step's base and h)."""
        if not self._trial:
            raise RuntimeError("accept() without a successful try_step()")
        self._state = self.trial_state()
        self._trial = False
        self.t += dt
        self.outputs.add(dt)

    # outputs: problem.MeshOutputs, from self.outputs

    # --- checkpoint/restart -------------------------------------------------------------------
    def _input_keys(self) -> np.ndarray:
        """The partition-independent key of each entry of state(): the mesh's input index of
        its node (w, chi, a: P1) or of its cell (gamma: DG0) times len(KEY_TAGS), plus the tag
        of its component (KEY_TAGS)."""
        fm, parts = self.forms, []
        for name in fm.components:
            Vi = fm.sub[name][0]
            n = len(self._state[self.blocks[name]])
            if name == "gamma":
                cells = compat.dg0_original_cell_indices(Vi)[:n // 2]
                index = np.repeat(cells, 2)
                tag = np.tile([KEY_TAGS.index("gamma_x"), KEY_TAGS.index("gamma_y")], n // 2)
            else:
                index = compat.p1_original_node_indices(Vi)[:n]
                tag = KEY_TAGS.index(name)
            parts.append(index * len(KEY_TAGS) + tag)
        return np.concatenate(parts)

    def checkpoint_state(self) -> dict:
        """The accepted state on this rank keyed per dof in the mesh's input numbering
        (_input_keys; fem_gouge.checkpoint.Distributed), so that a run on any number of ranks
        can continue it: "state" in the layout of state() (the stepper's D has it), t, the
        outputs' plastic strain, energy budget and boundary work, and the kept Jacobian
        (BorderedSolver.jacobian_state, the same keys in the solver's order; collective)."""
        from .checkpoint import Distributed
        keys = self._input_keys()
        dof_keys = np.empty_like(keys)
        dof_keys[self._perm] = keys
        n_keys = self.comm.allreduce(int(keys.max(initial=-1)), op=MPI.MAX) + 1
        return {"state": Distributed(keys, self.state()), "t": self.t,
                **self.outputs.checkpoint_state(),
                **self.solver.jacobian_state(dof_keys, n_keys)}

    def restore_state(self, data: dict):
        """Continue from checkpoint_state() of a run on the same mesh, its Distributed entries
        given at this rank's keys (fem_gouge.checkpoint.restore maps them to this partition;
        collective)."""
        self._accept_state(np.asarray(data["state"], dtype=float))
        self.t = float(data["t"])
        self.solver.restore_jacobian_state(data)
        self.outputs.restore_state(data)

    def stats(self) -> dict:
        sol = self.solver
        return dict(snes_iterations=sol.total_its, linear_solves=sol.total_linear,
                    jacobian_evaluations=sol.jacobian_evaluations,
                    matrix_updates=sol.matrix_updates,
                    cells=compat.num_cells_global(self.mesh), dofs=sol.N,
                    rejections=dict(self.rejections))


class ElasticOutputs:
    """Series, nodal output fields and profiles of an ElasticForms state (the forms' u, u_n and
    dt hold the accepted state, the base of its step and its h when add() is called)."""

    def __init__(self, forms: ElasticForms, L: float, x_c: float, period: float | None = None):
        self.forms, self.P, self.L, self.comm = forms, forms.P, L, forms.comm
        P, fm = self.P, forms
        Q = fm.Q
        self.T = compat.p1_space(fm.mesh, 2)
        self.fields = {name: compat.function(self.T if name == "tau" else Q, name)
                       for name in OUTPUT_FIELDS}
        self._values = {name: compat.values(f) for name, f in self.fields.items()}
        self._chi_dofs = fm.sub["chi"][1]
        self._a_dofs = fm.sub["a"][1] if fm.evolve_a else None
        # nodal averages by the vertex rule: int f q dx_v / int q dx_v
        q, qv = ufl.TestFunction(Q), ufl.TestFunction(self.T)
        dx_v = fm.dx_v
        self._nodal_forms = {"gdot_pl": compat.form(fm.gdot_pl * q * dx_v),
                             "tau_norm": compat.form(fm.tau_norm * q * dx_v),
                             "tau": compat.form(ufl.dot(fm.tau, qv) * dx_v)}
        self._nodal_vecs = {k: compat.create_vector(f) for k, f in self._nodal_forms.items()}
        self._mass = {}
        for space, test, key in ((Q, q, "scalar"), (self.T, qv, "vector")):
            m = compat.form((test if key == "scalar" else test[0] + test[1]) * dx_v)
            b = compat.create_vector(m)
            compat.assemble_vector_into(b, m)
            self._mass[key] = b.array_r.copy()
        # domain integrals (divided by |Omega|) of the series and energy rates
        chidot = (fm.chi - fm.chi_n) / fm.dt
        adot = (fm.a - fm.a_n) / fm.dt if fm.evolve_a else 0.0 * fm.chi
        # the band's energy rates (fem_gouge.energy.local_rates, diffusion_rate) with s -> |tau|
        rates = local_rates(P, fm.tau_norm, fm.chi, fm.a, chidot, adot, fm.gdot_pl)
        rates[DIFFUSION] = diffusion_rate(P, fm.tau_norm, fm.chi, fm.a, chidot)
        self._scalars = {k: compat.form(v) for k, v in dict(
            stress=fm.tau[1] * fm.dx_e,
            elastic_energy=ufl.dot(fm.tau, fm.tau) / (2.0 * P.G) * fm.dx_e,
            mean_gdot_pl=fm.gdot_pl * dx_v,
            mean_gdot_pl_sq=fm.gdot_pl * fm.gdot_pl * dx_v,
            **{k: r * dx_v for k, r in rates.items()}).items()}
        self._line = MidLine(fm.mesh)
        self._mid_plane = MidPlane(Q, x_c, period)
        self.energy = EnergyBudget(BAND_INTEGRATED)
        self._boundary = EnergyBudget()      # its plastic_work total: int stress gdot dt
        self._rows, self._row = [], None

    def _integrals(self, names) -> dict:
        local = np.array([compat.assemble_scalar_local(self._scalars[k]) for k in names])
        total = self.comm.allreduce(local, op=MPI.SUM) if self.comm.size > 1 else local
        return dict(zip(names, total / self.forms.volume))

    def _set_fields(self, dt: float | None):
        """The nodal fields of the current state; the plastic strain advanced by dt gdot_pl
        (None: unchanged)."""
        u, f = compat.values(self.forms.u), self._values
        f["chi"][:] = u[self._chi_dofs]
        f["a"][:] = u[self._a_dofs] if self._a_dofs is not None else self.P.a0
        for name, form in self._nodal_forms.items():
            b = self._nodal_vecs[name]
            compat.assemble_vector_into(b, form)
            n = len(b.array_r)
            f[name][:n] = b.array_r / self._mass["vector" if name == "tau" else "scalar"]
            compat.scatter_forward(self.fields[name])
        if dt is not None:
            f["plastic_strain"][:] += dt * f["gdot_pl"]
        f["Lambda"][:] = laws.Lambda(self.P, f["chi"])

    def _make_row(self, dt: float | None) -> dict:
        ints = self._integrals(("stress", "elastic_energy", "mean_gdot_pl", "mean_gdot_pl_sq")
                               + BAND_INTEGRATED)
        rates = {k: ints[k] for k in BAND_INTEGRATED}
        power = ints["stress"] * self.forms.gdot
        if dt is not None:
            self.energy.add(dt, rates)
            self._boundary.add(dt, dict.fromkeys(self.energy.totals, power))
        line = self._line.sample({k: self.fields[k] for k in ("chi", "a", "gdot_pl")})
        y = line["y"]
        i0, iL = int(np.argmin(np.abs(y))), int(np.argmin(np.abs(y - self.L)))
        cols = line_columns(y, i0, iL, line["chi"][None], line["a"][None],
                            line["gdot_pl"][None], self.P.a0)
        row = {"stress": ints["stress"], "mean_gdot_pl": ints["mean_gdot_pl"],
               **{k: float(v[0]) for k, v in cols.items()}, **self.energy.as_dict(),
               "elastic_energy": ints["elastic_energy"],
               "boundary_work": self._boundary.totals["plastic_work"],
               "tip": self._mid_plane.tip(self._values["gdot_pl"], self.forms.gdot),
               "integral_band_width": integral_width(2.0 * self.L, ints["mean_gdot_pl"],
                                                     ints["mean_gdot_pl_sq"])}
        return {c: float(row[c]) for c in SERIES_COLUMNS}

    def reset(self):
        """Start from the forms' state: no plastic strain, no energy, no rows (collective)."""
        self._values["plastic_strain"][:] = 0.0
        self.energy, self._boundary = EnergyBudget(BAND_INTEGRATED), EnergyBudget()
        self._restart()

    def _restart(self):
        """The fields and the current row of the forms' state; no rows to take (collective)."""
        self._set_fields(None)
        self._rows, self._row = [], self._make_row(None)

    def checkpoint_state(self) -> dict:
        """The plastic strain keyed by input node (fem_gouge.checkpoint.Distributed), the
        energy budget and that of the boundary work (its entries prefixed BOUNDARY)."""
        from .checkpoint import Distributed
        nodes = compat.p1_original_node_indices(self.forms.Q)
        return {"plastic_strain": Distributed(nodes, self._values["plastic_strain"].copy()),
                **self.energy.checkpoint_state(),
                **{BOUNDARY + k: v for k, v in self._boundary.checkpoint_state().items()}}

    def restore_state(self, data: dict):
        """From checkpoint_state() (at this rank's keys), the forms holding the restored state
        (collective)."""
        self.energy.restore_state(data)
        self._boundary.restore_state({k: data[BOUNDARY + k]
                                      for k in self._boundary.checkpoint_state()})
        self._values["plastic_strain"][:] = data["plastic_strain"]
        self._restart()

    def add(self, dt: float):
        self._set_fields(dt)
        self._row = self._make_row(dt)
        self._rows.append(self._row)

    def stress(self) -> float:
        return self._row["stress"]

    def take_series(self) -> dict:
        rows, self._rows = self._rows, []
        return {c: np.array([r[c] for r in rows]) for c in SERIES_COLUMNS}

    def series_row(self) -> dict:
        return dict(self._row)

    def output_fields(self) -> dict:
        return self.fields

    def profile(self) -> dict:
        """y and PROFILE_FIELDS along the mid-line x = W/2 (every rank)."""
        return self._line.sample({n: self.fields[n] for n in PROFILE_FIELDS})


class MidPlane:
    """The P1 nodes of the mid-plane y = 0 in the order of x, on every rank (collective).  A
    periodic layer (period: its length W) keeps those within half a period beyond x_c, x - x_c
    taken modulo W (the slaves on x = x_max left out: they are the nodes on x = x_min)."""

    def __init__(self, Q, x_c: float, period: float | None = None):
        self.comm, self.x_c = compat.mesh_comm(Q.mesh), float(x_c)
        n = compat.owned_nodes(Q)
        xy = compat.dof_coordinates(Q)[:n]
        scale = self.comm.allreduce(float(np.abs(xy).max(initial=0.0)), op=MPI.MAX)
        tol = 1e-12 * max(scale, 1.0)
        on = np.abs(xy[:, 1]) <= tol
        x = xy[:, 0]
        if period is not None:
            on &= x < layer_mod.x_extent(Q.mesh)[1] - tol
            x = self.x_c + np.mod(x - self.x_c, period)
            on &= x <= self.x_c + 0.5 * period + tol
        self._mine = np.flatnonzero(on)
        x = np.concatenate(self.comm.allgather(x[self._mine]))
        self._order = np.argsort(x, kind="stable")
        self.x = x[self._order]

    def tip(self, values: np.ndarray, gdot: float) -> float:
        """How far the band reaches along y = 0 from x_c: the farthest x - x_c (x >= x_c) where
        the nodal gdot_pl (values: the local array of its P1 function) exceeds the imposed rate
        gdot, linear between nodes (fem_gouge.widths.level_set_reach); 0 while no node flows
        that fast."""
        g = np.concatenate(self.comm.allgather(values[self._mine]))[self._order]
        return level_set_reach(self.x, g, gdot, self.x_c)
