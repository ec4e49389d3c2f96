"""The 1-D shear band problem (Sec. IX): chi(y, t), a(y, t) on [-L, L] and the uniform stress s(t),
stepped by fem_gouge.stepping.AdaptiveStepper (variable-order BDF).

    scn = scenario.load("disorder-limited")
    prob = BandProblem(scn)                       # comm=MPI.COMM_WORLD
    stepper = AdaptiveStepper(prob, runner.stepper_options(scn))
    stepper.run(scn.loading.end_strain / scn.loading.gdot,
                on_step=lambda info: rows.append(prob.series_row()))

BandProblem implements the stepping protocol (comm, state, rate, magnitude, error_blocks,
try_step, trial_state, accept(dt)) and offers series_columns, take_series() (the rows of the
steps accepted since the last call, computed together: see _sync), series_row() (the accepted
state's), profile(), field_writer(path) and stats().  State layout: the locally owned field entries (chi, or chi and a interleaved per
node), then s on the last rank only.  The forms (fem_gouge.forms) and the Newton solver
(fem_gouge.solver) are dimension independent; kind = 'layer' runs them on the 2-D layer, where
the profile, the point values and the widths are taken along the mid-line x = W/2
(fem_gouge.layer.MidLine) and the initial chi carries the perturbation along x.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from mpi4py import MPI

from . import compat
from . import laws
from . import layer as layer_mod
from . import mesh as mesh_mod
from .energy import ENERGY_COLUMNS, EnergyBudget, local_rates
from .forms import BandForms, initial_chi
from .params import ParameterError
from .problem import A_ROUNDOFF, S_MAGNITUDE_FLOOR
from .solver import BorderedSolver, NewtonOptions
from .widths import level_set_width


SERIES_BATCH = 64          # accepted steps whose outputs are computed together, at most
LOG_ENTRIES = 1_000_000    # and at most this many logged state entries (8 MB)
OUTPUT_FIELDS = ("chi", "a", "gdot_pl", "plastic_strain", "Lambda")
SERIES_COLUMNS = ("stress", "chi_center", "a_center", "gdot_pl_center", "a_edge", "mean_gdot_pl",
                  "band_width", "comminuted_width") + ENERGY_COLUMNS


class BandProblem:
    """The band problem of a Scenario on its mesh (or on `mesh` if given).

    forms.u / forms.s hold the Newton iterate (the trial state after a successful try_step),
    forms.u_n / forms.s_n the base of the step (fem_gouge.stepping: the BDF combination of past
    states) and forms.dt its h; the accepted state is kept apart."""

    series_columns = SERIES_COLUMNS

    def __init__(self, scn, comm=MPI.COMM_WORLD, mesh=None):
        if scn.kind not in ("band", "layer"):
            raise ParameterError(f"scenario {scn.name!r} has kind {scn.kind!r}; BandProblem "
                                 "needs kind = 'band'")
        self.scn, self.P, self.comm = scn, scn.params, comm
        self.mesh = mesh if mesh is not None else mesh_mod.from_options(
            comm, scn.mesh, layer=scn.kind == "layer")
        self.L = scn.mesh.L
        self.forms = fm = BandForms(self.P, self.mesh, scn.loading.gdot)
        self.solver = BorderedSolver(fm, NewtonOptions.from_solver_options(scn.solver))
        self.bs = compat.block_size(fm.V)
        self.n_f = self.solver.n_f
        self.owns_s = bool(self.solver.n_s)

        # initial state: eq:x_init (on a 2-D layer modulated along x), a = a0, s = s_init
        xy = compat.dof_coordinates(fm.V)
        y = xy[:, mesh_mod.y_axis(self.mesh)]
        ini = scn.initial
        u = compat.values(fm.u)
        u[0::self.bs] = initial_chi(ini.chibar, ini.chip, ini.k, self.L, y,
                                    layer_mod.modulation(ini, self.mesh, xy[:, 0]))
        if fm.evolve_a:
            u[1::self.bs] = self.P.a0
        compat.values(fm.u_n)[:] = u
        compat.set_constant(fm.s, scn.loading.s_init)
        compat.set_constant(fm.s_n, scn.loading.s_init)
        self._u_acc = u.copy()               # accepted state: all local entries incl. ghosts
        self._s_acc = float(scn.loading.s_init)
        self._set_a_cap()
        self.t = 0.0
        self._trial = None                   # (t_new, dt) of the last successful try_step
        self.energy = EnergyBudget()
        self._s_floor = S_MAGNITUDE_FLOOR * self.P.s0

        # output: scalar P1 functions; the vertex rule makes every field a nodal law of the
        # nodal unknowns, so they are set from the state without interpolation
        self.Q, nodes = compat.p1_component_space(fm.V)
        self._chi_index = nodes * self.bs
        self.fields = {name: compat.function(self.Q, name) for name in OUTPUT_FIELDS}
        # the local arrays of the fields and of forms.u, forms.u_n (fixed for their lifetime)
        self._values = {name: compat.values(f) for name, f in self.fields.items()}
        self._u_values, self._un_values = compat.values(fm.u), compat.values(fm.u_n)
        self._values["a"][:] = self.P.a0
        self._n_q = compat.owned_nodes(self.Q)
        y_q = compat.dof_coordinates(self.Q)[:self._n_q, mesh_mod.y_axis(self.mesh)]
        y_all = np.hstack(self.comm.allgather(y_q))
        self._y_order = np.argsort(y_all, kind="stable")
        self._y_sorted = y_all[self._y_order]
        self._i_center = int(np.argmin(np.abs(self._y_sorted)))
        self._i_edge = int(np.argmin(np.abs(self._y_sorted - self.L)))
        # vertex-rule weights int v_i dx_v of the owned nodes, in the order of Q
        self._w_q = self.solver.w[self._chi_index[:self._n_q]]
        self._midline = layer_mod.MidLine(self.mesh) if compat.gdim(self.mesh) == 2 else None
        # a 2-D layer samples its mid-line from the fields of one state: batches of one step
        self.series_batch = 1 if self._midline is not None else \
            int(np.clip(LOG_ENTRIES // (2 * u.size), 1, SERIES_BATCH))
        self._reset_outputs()
        self.rejections = {}

    # --- stepping protocol ---------------------------------------------------------------------
    def _pack(self, u_all: np.ndarray, s: float) -> np.ndarray:
        parts = [u_all[:self.n_f]]
        if self.owns_s:
            parts.append([s])
        return np.concatenate(parts)

    def state(self) -> np.ndarray:
        return self._pack(self._u_acc, self._s_acc)

    def trial_state(self) -> np.ndarray:
        return self._pack(self._u_values, compat.constant_value(self.forms.s))

    def magnitude(self, u: np.ndarray) -> np.ndarray:
        """Error scale per entry: chi^2 for chi (gdot_pl ~ exp(-1/chi): the error in 1/chi), |a|,
        and |s| with a floor of 1e-3 s0 -- as fem_gouge.point.PointProblem."""
        m = np.abs(u)
        chi = m[:self.n_f:self.bs]
        chi *= chi
        if self.owns_s and m[self.n_f] < self._s_floor:
            m[self.n_f] = self._s_floor
        return m

    def error_blocks(self) -> list:
        """Slices of state() for the stepper's block-wise RMS error norm: the chi entries, the a
        entries (when a evolves) and s (present on the last rank only; empty elsewhere)."""
        return [slice(k, self.n_f, self.bs) for k in range(self.bs)] \
            + [slice(self.n_f, self.n_f + (1 if self.owns_s else 0))]

    def _load(self, function, constant, vec):
        """function (forms.u or forms.u_n), constant <- vec (owned entries + s on the last
        rank), or the accepted state when vec is None."""
        values = self._u_values if function is self.forms.u else self._un_values
        if vec is None:
            values[:] = self._u_acc
            compat.set_constant(constant, self._s_acc)
            return
        values[:self.n_f] = vec[:self.n_f]
        s = vec[self.n_f] if self.owns_s else None
        if self.comm.size > 1:
            compat.scatter_forward(function)
            s = self.comm.bcast(s, root=self.solver.owner)
        compat.set_constant(constant, s)

    def _restore(self):
        self._load(self.forms.u, self.forms.s, None)

    def rate(self) -> np.ndarray:
        """du/dt at the accepted state: minus the scaled residual with base = state, h = 1."""
        fm, sol = self.forms, self.solver
        self._restore()
        self._load(fm.u_n, fm.s_n, None)
        compat.set_constant(fm.dt, 1.0)
        sol.pack(out=sol.x.array)
        sol.residual(None, sol.x, sol.r)
        return -sol.r.array_r * sol.x_scale

    def try_step(self, t: float, h: float, base=None, guess=None, newton=None,
                 jacobian: str = "every"):
        """Solve (u - base)/h = f(u) by Newton from guess (None: the accepted state; base None:
        the accepted state, i.e. a backward Euler step of length h); see fem_gouge.stepping."""
        self._trial = None
        self._load(self.forms.u_n, self.forms.s_n, base)
        self._load(self.forms.u, self.forms.s, guess)
        compat.set_constant(self.forms.dt, h)
        ok, its, reason = self.solver.solve(newton, jacobian)
        if ok:
            reason = self._check_trial()
            ok = reason == ""
        if not ok:
            key = reason.split(" (")[0]
            self.rejections[key] = self.rejections.get(key, 0) + 1
            self._restore()
            return False, its, reason
        self._trial = t
        return True, its, ""

    def _set_a_cap(self):
        """The largest admissible a of a trial state: the accepted a plus round-off."""
        if self.forms.evolve_a:
            self._a_cap = self._u_acc[1:self.n_f:self.bs] * (1 + A_ROUNDOFF)

    def _check_trial(self) -> str:
        """'' if the trial state is admissible, else why not (collective)."""
        fm = self.forms
        u = self._u_values[:self.n_f]
        s = compat.constant_value(fm.s)
        flags = [not (np.isfinite(u.sum()) and math.isfinite(s)),
                 not u[0::self.bs].min(initial=np.inf) > 0]
        if fm.evolve_a:
            a = u[1::self.bs]
            flags += [not a.min(initial=np.inf) > 0,
                      bool((a - self._a_cap).max(initial=-np.inf) > 0)]
        else:
            flags += [False, False]
        if self.comm.size > 1:
            local = np.array(flags, dtype=np.int32)
            flags = np.empty_like(local)
            self.comm.Allreduce(local, flags, op=MPI.MAX)
        for flag, why in zip(flags, ("non-finite state", "chi <= 0", "a <= 0",
                                     "a increased (a must be non-increasing)")):
            if flag:
                return why
        return ""

    def accept(self, dt: float):
        """Make the trial state the accepted one.  The step's outputs (series row, energy,
        plastic strain) are computed later, for many steps at once (_sync)."""
        if self._trial is None:
            raise RuntimeError("accept() without a successful try_step()")
        self._u_acc = self._u_values.copy()
        self._s_acc = compat.constant_value(self.forms.s)
        self._set_a_cap()
        self._log.append((dt, compat.constant_value(self.forms.dt), self._s_acc,
                          self._u_acc, self._un_values.copy()))
        self.t += dt
        self._trial = None
        if len(self._log) >= self.series_batch:
            self._sync()

    # --- checkpoint/restart -------------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """The accepted state on this rank, keyed by the mesh's input node numbering
        (fem_gouge.checkpoint.Distributed: node * bs + component, the stress N_f), so that a
        run on any number of ranks can continue it: "state" in the layout of state() (the
        stepper's D has it), "u" and "plastic_strain" at all local nodes (ghosts included),
        the kept Jacobian (BorderedSolver.jacobian_state) and the global scalars (collective)."""
        from .checkpoint import Distributed
        self._sync()
        bs = self.bs
        node = compat.p1_original_node_indices(self.forms.V)
        u_keys = (node[:, None] * bs + np.arange(bs)).ravel()
        state_keys = np.append(u_keys[:self.n_f], np.full(int(self.owns_s), self.solver.N_f))
        return {"state": Distributed(state_keys, self.state()),
                "u": Distributed(u_keys, self._u_acc.copy()), "s": self._s_acc, "t": self.t,
                "plastic_strain": Distributed(node[self._chi_index // bs],
                                              self._values["plastic_strain"].copy()),
                **self.solver.jacobian_state(node), **self.energy.checkpoint_state()}

    def restore_state(self, data: dict):
        """Continue from checkpoint_state() of a run on the same mesh, its Distributed entries
        given at this rank's keys (fem_gouge.checkpoint.restore maps them to this partition)."""
        self._u_acc = np.array(data["u"], dtype=float)
        self._s_acc, self.t = float(data["s"]), float(data["t"])
        self._set_a_cap()
        self.energy.restore_state(data)
        self.solver.restore_jacobian_state(data)
        self._restore()
        self._load(self.forms.u_n, self.forms.s_n, None)
        self._reset_outputs()
        self._values["plastic_strain"][:] = data["plastic_strain"]
        self._trial = None

    # --- derived quantities ---------------------------------------------------------------------
    def _domain_means(self, nodal) -> np.ndarray:
        """Domain means of nodal values (rows of nodal at the owned nodes of Q) by the vertex
        rule, sum_i w_i f_i / |Omega|: what assembling f dx_v gives, without the assembly
        (collective)."""
        local = np.asarray(nodal) @ self._w_q
        if self.comm.size > 1:
            local = self.comm.allreduce(local, op=MPI.SUM)
        return local / self.forms.volume

    def _nodal(self, U):
        """chi and a at all local nodes of Q (owned, then ghosts), one row per local array of V
        in the rows of U (a: a0 if not evolved)."""
        return U[:, self._chi_index], (U[:, self._chi_index + 1] if self.forms.evolve_a
                                       else self.P.a0)

    def _nodal_laws(self, s, U):
        """chi, a and gdot_pl (eq:D_pl) at all local nodes of Q for the states in the rows of U
        with stresses s."""
        chi, a = self._nodal(U)
        return chi, a, laws.gdot_pl(self.P, s[:, None], chi, a)

    def _owned(self, *nodal):
        """The owned-node columns of arrays from _nodal or _nodal_laws (a0 stays a number)."""
        return tuple(v[:, :self._n_q] if np.ndim(v) else v for v in nodal)

    def _set_fields(self, chi, a, g):
        """chi, a, gdot_pl of the output fields from the last rows of _nodal_laws' arrays;
        Lambda, which only the output needs, in output_fields."""
        f = self._values
        f["chi"][:] = chi[-1]
        if self.forms.evolve_a:
            f["a"][:] = a[-1]
        f["gdot_pl"][:] = g[-1]

    def _reset_outputs(self):
        """No logged steps or rows; fields and the current row from the accepted state (start,
        restart)."""
        self._log, self._rows = [], []
        s = np.array([self._s_acc])
        nodal = self._nodal_laws(s, self._u_acc[None, :])
        self._set_fields(*nodal)
        self._current_row = self._state_rows(s, *self._owned(*nodal), self.energy.as_dict())

    def _sync(self):
        """Bring the outputs up to date with the steps accepted since the last call: their
        series rows (kept for take_series), the energy budget, the plastic strain and the
        output fields.  Vectorised over the steps: per step, this bookkeeping would cost as
        much as the Newton solve of a 1-D band (collective)."""
        if not self._log:
            return
        dt, h, s, U, base = (np.array(c) for c in zip(*self._log))
        self._log = []
        # gdot_pl at the owned and the ghost nodes: the plastic strain field is sampled at
        # both (2-D mid-line); only the owned ones enter the means and the rows
        nodal = self._nodal_laws(s, U)
        chi, a, g = self._owned(*nodal)
        chi_b, a_b = self._owned(*self._nodal(base))
        adot = (a - a_b) / h[:, None] if self.forms.evolve_a else 0.0
        rates = local_rates(self.P, s[:, None], chi, a, (chi - chi_b) / h[:, None], adot, g)
        means = self._domain_means(np.stack([np.broadcast_to(r, g.shape) for r in
                                             rates.values()]))
        totals = self.energy.add_steps(dt, dict(zip(rates, means)))
        ps = self._values["plastic_strain"]
        ps[:] = np.cumsum(np.vstack([ps, dt[:, None] * nodal[2]]), axis=0)[-1]
        self._set_fields(*nodal)
        rows = self._state_rows(s, chi, a, g, totals)
        self._rows.append(rows)
        self._current_row = {c: v[-1:] for c, v in rows.items()}

    def _state_rows(self, s, chi, a, g, energy_totals) -> dict:
        """The series columns (arrays over the states with stresses s and owned nodal values
        chi, a, g in rows) with the given energy totals.  On a 2-D layer the values along the
        mid-line are those of the output fields, so the rows must be the accepted state alone
        (series_batch = 1)."""
        if self._midline is not None:
            line = self._midline.sample({k: self.fields[k] for k in ("chi", "a", "gdot_pl")})
            y = line["y"]
            i0, iL = int(np.argmin(np.abs(y))), int(np.argmin(np.abs(y - self.L)))
            chi_y, a_y, g_y = (line[k][None, :] for k in ("chi", "a", "gdot_pl"))
            mean_g = self._domain_means(self._values["gdot_pl"][:self._n_q][None, :])
        else:
            y, i0, iL = self._y_sorted, self._i_center, self._i_edge
            chi_y, a_y, g_y = self._sorted_by_y(np.stack([chi, np.broadcast_to(a, chi.shape), g]))
            mean_g = self._domain_means(g)
        rows = dict(stress=np.asarray(s, dtype=float), chi_center=chi_y[:, i0],
                    a_center=a_y[:, i0], gdot_pl_center=g_y[:, i0], a_edge=a_y[:, iL],
                    mean_gdot_pl=mean_g,
                    band_width=level_set_width(y, g_y, 0.5 * g_y.max(axis=1)),
                    comminuted_width=level_set_width(y, a_y, 0.5 * self.P.a0, above=False))
        rows.update({k: np.broadcast_to(v, rows["stress"].shape)
                     for k, v in energy_totals.items()})
        return rows

    def take_series(self) -> dict:
        """The series columns of every step accepted since the last call, in order
        ({column: array}; collective)."""
        self._sync()
        rows, self._rows = self._rows, []
        if not rows:
            return {c: np.empty(0) for c in SERIES_COLUMNS}
        return {c: np.concatenate([r[c] for r in rows]) for c in SERIES_COLUMNS}

    def series_row(self) -> dict:
        """The series row of the accepted state (collective; valid on every rank).  Does not
        consume the rows that take_series returns."""
        self._sync()
        return {c: float(v[0]) for c, v in self._current_row.items()}

    def output_fields(self) -> dict:
        """The fields of OUTPUT_FIELDS, Lambda = 2 exp(-1/chi) (eq:Lambda_eq) brought up to date."""
        self._sync()
        self._values["Lambda"][:] = laws.Lambda(self.P, self._values["chi"])
        return self.fields

    @property
    def stress(self) -> float:
        return self._s_acc

    def _gathered(self, names=("chi", "a", "gdot_pl")) -> dict:
        """Nodal arrays of the accepted state sorted by y, on every rank (2-D: along the
        mid-line)."""
        self._sync()
        if self._midline is not None:
            return self._midline.sample({n: self.fields[n] for n in names})
        allv = self._sorted_by_y(np.vstack([self._values[n][:self._n_q] for n in names]))
        out = {"y": self._y_sorted}
        out.update({n: allv[i] for i, n in enumerate(names)})
        return out

    def _sorted_by_y(self, local: np.ndarray) -> np.ndarray:
        """Arrays of owned nodal values (last axis) of every rank, in the order of _y_sorted
        (collective)."""
        allv = local if self.comm.size == 1 else np.concatenate(self.comm.allgather(local),
                                                                 axis=-1)
        return allv[..., self._y_order]

    def profile(self) -> dict:
        """y, chi, a, gdot_pl (and plastic_strain, Lambda) at the nodes, sorted by y (every rank)."""
        self.output_fields()
        return self._gathered(("chi", "a", "gdot_pl", "plastic_strain", "Lambda"))

    def field_writer(self, path):
        return FieldWriter(self, path)

    def stats(self) -> dict:
        return dict(snes_iterations=self.solver.total_its,
                    linear_solves=self.solver.total_linear,
                    jacobian_evaluations=self.solver.jacobian_evaluations,
                    matrix_updates=self.solver.matrix_updates,
                    cells=compat.num_cells_global(self.mesh),
                    nodes=compat.global_nodes(self.forms.V),
                    dofs=self.solver.N,
                    rejections=dict(self.rejections))


class FieldWriter:
    """XDMF time series of the P1 fields chi, a, gdot_pl, plastic_strain, Lambda.

    dolfinx's XDMFFile writes the heavy data (HDF5) and one temporal collection per function;
    close() then rewrites the small XML index on rank 0 into one temporal collection whose
    grids carry all fields of a time (and spells the interval topology 'Polyline' as the XDMF
    standard does), the layout meshio's TimeSeriesReader and ParaView both read."""

    def __init__(self, problem: BandProblem, path):
        """Write to path; if path exists (a resumed run), write a segment file beside it and
        append the segment's times to path on close()."""
        self.problem = problem
        self.main = Path(path)
        self._xdmf = None
        self._closed = True

    def _open(self):
        self.path = self.main
        if self.main.exists():
            k = 1
            while self.main.with_name(f"{self.main.stem}.part{k}.xdmf").exists():
                k += 1
            self.path = self.main.with_name(f"{self.main.stem}.part{k}.xdmf")
        self.problem.comm.barrier()
        self._xdmf = compat.XDMFWriter(self.problem.comm, self.path, self.problem.mesh)
        self._closed = False

    def write(self, t: float):
        if self._closed:
            self._open()
        fields = self.problem.output_fields()
        for name in OUTPUT_FIELDS:
            self._xdmf.write_function(fields[name], t)

    def sync(self):
        """Close the current file so that everything written so far survives a hard kill; the
        next write() starts a new segment (called at every checkpoint)."""
        self.close()

    def close(self):
        if self._closed:
            return
        self._closed = True
        self._xdmf.close()
        self.problem.comm.barrier()
        if self.problem.comm.rank == 0:
            merge_xdmf_collections(self.path)
            if self.path != self.main:
                append_xdmf(self.main, self.path)
        self.problem.comm.barrier()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


XINCLUDE = "http://www.w3.org/2001/XInclude"


def merge_xdmf_collections(path):
    """Rewrite an XDMF file with one temporal collection per function into one collection of
    grids, one per time, each holding every function's attribute at that time."""
    import xml.etree.ElementTree as ET
    ET.register_namespace("xi", XINCLUDE)
    tree = ET.parse(str(path))
    domain = tree.getroot().find("Domain")
    grids = list(domain)
    collections = [g for g in grids if g.get("GridType") == "Collection"]
    for g in grids:
        topo = g.find("Topology")
        if topo is not None and topo.get("TopologyType") == "PolyLine":
            topo.set("TopologyType", "Polyline")
    if not collections:
        tree.write(str(path), xml_declaration=True, encoding="utf-8")
        return
    times = {}
    for coll in collections:
        for step in coll.findall("Grid"):
            t = step.find("Time").get("Value")
            entry = times.setdefault(t, {"include": step.find(f"{{{XINCLUDE}}}include"),
                                         "attributes": []})
            entry["attributes"] += step.findall("Attribute")
        domain.remove(coll)
    merged = ET.SubElement(domain, "Grid", Name="fields", GridType="Collection",
                           CollectionType="Temporal")
    for t in sorted(times, key=float):
        step = ET.SubElement(merged, "Grid", Name="fields", GridType="Uniform")
        if times[t]["include"] is not None:
            step.append(times[t]["include"])
        ET.SubElement(step, "Time", Value=t)
        for att in times[t]["attributes"]:
            step.append(att)
    ET.indent(tree)
    tree.write(str(path), xml_declaration=True, encoding="utf-8")


def _temporal_collection(domain):
    return next(g for g in domain if g.get("GridType") == "Collection")


def append_xdmf(main, segment):
    """Append the time steps of the XDMF file `segment` (same fields, its own mesh copy) to the
    temporal collection of `main`; the segment's steps carry their mesh explicitly, so that
    main's index stays valid whatever order the meshes were written in."""
    import copy
    import xml.etree.ElementTree as ET
    ET.register_namespace("xi", XINCLUDE)
    main_tree, seg_tree = ET.parse(str(main)), ET.parse(str(segment))
    seg_domain = seg_tree.getroot().find("Domain")
    mesh_grid = next(g for g in seg_domain if g.get("GridType") == "Uniform")
    topology, geometry = mesh_grid.find("Topology"), mesh_grid.find("Geometry")
    collection = _temporal_collection(main_tree.getroot().find("Domain"))
    for step in _temporal_collection(seg_domain).findall("Grid"):
        include = step.find(f"{{{XINCLUDE}}}include")
        if include is not None:
            step.remove(include)
        step.insert(0, copy.deepcopy(geometry))
        step.insert(0, copy.deepcopy(topology))
        collection.append(step)
    ET.indent(main_tree)
    main_tree.write(str(main), xml_declaration=True, encoding="utf-8")


def truncate_xdmf(path, t_max: float):
    """Drop the time steps after t_max from an XDMF time series (restart from a checkpoint), and
    the segment files of a killed run that its index does not list."""
    import xml.etree.ElementTree as ET
    ET.register_namespace("xi", XINCLUDE)
    path = Path(path)
    listed = path.read_text()
    for segment in path.parent.glob(f"{path.stem}.part*.xdmf"):
        if f"{segment.stem}.h5" not in listed:
            segment.unlink()
            segment.with_suffix(".h5").unlink(missing_ok=True)
    tree = ET.parse(str(path))
    collection = _temporal_collection(tree.getroot().find("Domain"))
    for step in collection.findall("Grid"):
        if float(step.find("Time").get("Value")) > t_max * (1 + 1e-12):
            collection.remove(step)
    tree.write(str(path), xml_declaration=True, encoding="utf-8")
