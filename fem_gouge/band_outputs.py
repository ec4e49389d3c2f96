"""What a band or layer run reports, computed from its accepted states: the series columns
(SERIES_COLUMNS; units in fem_gouge.output.UNITS), the profiles along y, the output fields
(OUTPUT_FIELDS, P1), the plastic strain and the energy budget (fem_gouge.energy).

BandOutputs keeps the accepted steps (AcceptedStep) and computes their outputs together, for up
to `batch` steps at once, vectorised over the steps: per step, this bookkeeping would cost as
much as the Newton solve of a 1-D band.  Values along y come from a sampler: SortedNodes on a
1-D band (every node, sorted by y), MidLine on a 2-D layer (the line x = W/2, evaluated from
the fields of one state, so its batches are single steps).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from mpi4py import MPI

from . import compat, laws
from . import mesh as mesh_mod
from .energy import (BAND_ENERGY_COLUMNS, BAND_INTEGRATED, DIFFUSION, EnergyBudget, diffusion_rate,
                     local_rates)
from .layer import x_extent
from .params import ParameterError
from .widths import level_set_width

SERIES_BATCH = 64          # accepted steps whose outputs are computed together, at most
LOG_ENTRIES = 1_000_000    # and at most this many logged state entries (8 MB)
OUTPUT_FIELDS = ("chi", "a", "gdot_pl", "plastic_strain", "Lambda")
STZ_FIELDS = ("m",)        # output fields of the transient closure besides its Lambda
LINE_FIELDS = ("chi", "a", "gdot_pl")          # the fields the series are taken from
SERIES_COLUMNS = ("stress", "chi_center", "a_center", "gdot_pl_center", "a_edge", "mean_gdot_pl",
                  "band_width", "comminuted_width") + BAND_ENERGY_COLUMNS


def line_columns(y, i_center: int, i_edge: int, chi_y, a_y, g_y, a0: float) -> dict:
    """The series columns taken along y (sorted nodes y; chi, a, gdot_pl there in the rows of
    chi_y, a_y, g_y, one row per state): the values at the centre and the edge, the band width
    (where gdot_pl exceeds half its maximum) and the comminuted width (where a < a0/2)."""
    return dict(chi_center=chi_y[:, i_center], a_center=a_y[:, i_center],
                gdot_pl_center=g_y[:, i_center], a_edge=a_y[:, i_edge],
                band_width=level_set_width(y, g_y, 0.5 * g_y.max(axis=1)),
                comminuted_width=level_set_width(y, a_y, 0.5 * a0, above=False))


class AcceptedStep(NamedTuple):
    """One accepted step, as its outputs need it."""
    dt: float                  # its length
    h: float                   # the h of its implicit solve (u - base)/h = f(u)
    stress: float
    fields: np.ndarray         # the local array of the state's fields (owned, then ghosts)
    base_fields: np.ndarray    # the same of the solve's base


class SortedNodes:
    """The nodes of a 1-D band sorted by y: gathers owned nodal values of every rank into that
    order (collective)."""

    def __init__(self, comm, y_owned: np.ndarray, L: float):
        self.comm = comm
        y_all = np.hstack(comm.allgather(y_owned))
        self._order = np.argsort(y_all, kind="stable")
        self.y = y_all[self._order]
        self.i_center = int(np.argmin(np.abs(self.y)))
        self.i_edge = int(np.argmin(np.abs(self.y - L)))

    def along(self, local: np.ndarray) -> np.ndarray:
        """Arrays of owned nodal values (last axis) of every rank, in the order of y."""
        allv = local if self.comm.size == 1 else np.concatenate(self.comm.allgather(local),
                                                                 axis=-1)
        return allv[..., self._order]


class MidLine:
    """Point values of P1 fields along the mid-line x = (x_min + x_max)/2 of a 2-D layer, at the
    y of the nodes on the left edge x = x_min (the graded 1-D node set; on a structured mesh with
    an even nx the mid-line nodes themselves).  Each point is evaluated by the lowest rank that
    holds a cell containing it and summed over ranks (exact: the others add zeros), so every rank
    gets the same values for any partition."""

    def __init__(self, mesh):
        self.comm = comm = compat.mesh_comm(mesh)
        x0, x1 = x_extent(mesh)
        y0, y1 = mesh_mod.y_extent(mesh)
        scale = max(abs(x0), abs(x1), abs(y0), abs(y1), 1.0)     # the same on every rank
        xy = mesh.geometry.x
        edge = xy[np.abs(xy[:, 0] - x0) <= 1e-12 * scale, 1]
        y = np.unique(np.round(np.concatenate(comm.allgather(edge)) / scale, 12)) * scale
        self.x = 0.5 * (x0 + x1)
        self.y = y
        self.points = np.column_stack([np.full_like(y, self.x), y, np.zeros_like(y)])
        cells = compat.first_colliding_cells(mesh, self.points)
        holder = np.where(cells >= 0, comm.rank, comm.size).astype(np.int32)
        first = np.empty_like(holder)
        comm.Allreduce(holder, first, op=MPI.MIN)
        if np.any(first == comm.size):
            raise ParameterError("the mid-line x = W/2 leaves the mesh")
        self._mine = np.flatnonzero(first == comm.rank)
        self._cells = cells[self._mine]

    def sample(self, functions: dict) -> dict:
        """{"y": y, name: values along the line} for scalar Functions {name: u} (collective)."""
        local = np.zeros((len(functions), len(self.y)))
        for i, u in enumerate(functions.values()):
            if len(self._mine):
                local[i, self._mine] = compat.eval_at(u, self.points[self._mine],
                                                      self._cells)[:, 0]
        total = np.empty_like(local)
        self.comm.Allreduce(local, total, op=MPI.SUM)
        out = {"y": self.y.copy()}
        out.update({name: total[i] for i, name in enumerate(functions)})
        return out


class BandOutputs:
    """The outputs of the accepted steps of a BandProblem (see module).  forms: its BandForms;
    weights: the vertex-rule weights int v_i dx_v of the owned rows of forms.V (the solver's);
    L: the half-width (y = L is the edge of the series' a_edge)."""

    def __init__(self, forms, weights: np.ndarray, L: float):
        self.forms, self.P, self.L = forms, forms.P, L
        self.comm = forms.comm
        V = forms.V
        self.bs = compat.block_size(V)
        # output: scalar P1 functions; the vertex rule makes every field a nodal law of the
        # nodal unknowns, so they are set from the state without interpolation
        self.Q, nodes = compat.p1_component_space(V)
        self._chi_index = nodes * self.bs
        comps = forms.components
        self._stz_index = tuple(nodes * self.bs + comps.index(c) for c in ("Lambda", "mu")) \
            if forms.transient else None
        self.field_names = OUTPUT_FIELDS + (STZ_FIELDS if forms.transient else ())
        self.fields = {name: compat.function(self.Q, name) for name in self.field_names}
        self._values = {name: compat.values(f) for name, f in self.fields.items()}
        self._values["a"][:] = self.P.a0
        self._n_q = compat.owned_nodes(self.Q)
        self._w_q = weights[self._chi_index[:self._n_q]]
        mesh = forms.mesh
        if compat.gdim(mesh) == 2:
            self._line, self._nodes = MidLine(mesh), None
            self.batch = 1
        else:
            y_q = compat.dof_coordinates(self.Q)[:self._n_q, mesh_mod.y_axis(mesh)]
            self._line, self._nodes = None, SortedNodes(self.comm, y_q, L)
            entries = compat.values(forms.u).size
            self.batch = int(np.clip(LOG_ENTRIES // (2 * entries), 1, SERIES_BATCH))
        self.energy = EnergyBudget(BAND_INTEGRATED)
        self._log, self._rows, self._current_row = [], [], None

    # --- nodal values -----------------------------------------------------------------------
    def _nodal(self, U):
        """chi and a at all local nodes of Q (owned, then ghosts), one row per local array of
        forms.V in the rows of U (a: a0 if not evolved)."""
        return U[:, self._chi_index], (U[:, self._chi_index + 1] if self.forms.evolve_a
                                       else self.P.a0)

    def _nodal_stz(self, U):
        """The transient closure's (Lambda, mu) at all local nodes of Q in the rows of U, or
        None (quasi-stationary closure)."""
        return None if self._stz_index is None else tuple(U[:, i] for i in self._stz_index)

    def _nodal_laws(self, s, U):
        """chi, a and gdot_pl (eq:D_pl) at all local nodes of Q for the states in the rows of U
        with stresses s."""
        chi, a = self._nodal(U)
        return chi, a, laws.gdot_pl(self.P, s[:, None], chi, a, self._nodal_stz(U))

    def _owned(self, *nodal):
        """The owned-node columns of arrays from _nodal or _nodal_laws (a0 stays a number)."""
        return tuple(v[:, :self._n_q] if np.ndim(v) else v for v in nodal)

    def _domain_means(self, nodal) -> np.ndarray:
        """Domain means of nodal values (rows of nodal at the owned nodes of Q) by the vertex
        rule, sum_i w_i f_i / |Omega|: what assembling f dx_v gives, without the assembly
        (collective)."""
        local = np.asarray(nodal) @ self._w_q
        if self.comm.size > 1:
            local = self.comm.allreduce(local, op=MPI.SUM)
        return local / self.forms.volume

    def _set_fields(self, chi, a, g, stz=None):
        """chi, a, gdot_pl of the output fields from the last rows of _nodal_laws' arrays, and
        the transient closure's Lambda and m = tanh(mu) from those of _nodal_stz; the
        quasi-stationary Lambda, which only the output needs, in output_fields."""
        f = self._values
        f["chi"][:] = chi[-1]
        if self.forms.evolve_a:
            f["a"][:] = a[-1]
        f["gdot_pl"][:] = g[-1]
        if stz is not None:
            f["Lambda"][:], f["m"][:] = stz[0][-1], np.tanh(stz[1][-1])

    # --- steps ------------------------------------------------------------------------------
    def reset(self, stress: float, fields: np.ndarray, plastic_strain=None):
        """No logged steps or rows; fields and the current row from the state (start, restart,
        a state set from outside); the plastic strain at the nodes of Q (None: unchanged)."""
        self._log, self._rows = [], []
        if plastic_strain is not None:
            self._values["plastic_strain"][:] = plastic_strain
        s = np.array([stress])
        nodal = self._nodal_laws(s, fields[None, :])
        self._set_fields(*nodal, self._nodal_stz(fields[None, :]))
        self._current_row = self._rows_of(s, *self._owned(*nodal), self.energy.as_dict())

    def add(self, step: AcceptedStep):
        """Log an accepted step; its outputs are computed with the next batch."""
        self._log.append(step)
        if len(self._log) >= self.batch:
            self.sync()

    def sync(self):
        """Bring the outputs up to date with the steps logged since the last call: their series
        rows (kept for take_series), the energy budget, the plastic strain and the output
        fields (collective)."""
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
        chidot = (chi - chi_b) / h[:, None]
        stz = self._nodal_stz(U)
        stz_owned = None if stz is None else self._owned(*stz)
        Lambdadot = None if stz is None else \
            (stz_owned[0] - self._owned(self._nodal_stz(base)[0])[0]) / h[:, None]
        rates = local_rates(self.P, s[:, None], chi, a, chidot, adot, g, Lambdadot)
        rates[DIFFUSION] = diffusion_rate(self.P, s[:, None], chi, a, chidot, stz_owned)
        means = self._domain_means(np.stack([np.broadcast_to(r, g.shape) for r in
                                             rates.values()]))
        totals = self.energy.add_steps(dt, dict(zip(rates, means)))
        ps = self._values["plastic_strain"]
        ps[:] = np.cumsum(np.vstack([ps, dt[:, None] * nodal[2]]), axis=0)[-1]
        self._set_fields(*nodal, stz)
        rows = self._rows_of(s, chi, a, g, totals)
        self._rows.append(rows)
        self._current_row = {c: v[-1:] for c, v in rows.items()}

    def _rows_of(self, s, chi, a, g, energy_totals) -> dict:
        """The series columns (arrays over the states with stresses s and owned nodal values
        chi, a, g in rows) with the given energy totals.  On a 2-D layer the values along the
        mid-line are those of the output fields, so the rows must be the last state alone
        (batch = 1)."""
        if self._line is not None:
            line = self._line.sample({k: self.fields[k] for k in LINE_FIELDS})
            y = line["y"]
            i0, iL = int(np.argmin(np.abs(y))), int(np.argmin(np.abs(y - self.L)))
            chi_y, a_y, g_y = (line[k][None, :] for k in LINE_FIELDS)
            mean_g = self._domain_means(self._values["gdot_pl"][:self._n_q][None, :])
        else:
            nodes = self._nodes
            y, i0, iL = nodes.y, nodes.i_center, nodes.i_edge
            chi_y, a_y, g_y = nodes.along(np.stack([chi, np.broadcast_to(a, chi.shape), g]))
            mean_g = self._domain_means(g)
        rows = dict(stress=np.asarray(s, dtype=float), mean_gdot_pl=mean_g,
                    **line_columns(y, i0, iL, chi_y, a_y, g_y, self.P.a0))
        rows = {c: rows[c] for c in SERIES_COLUMNS if c in rows}
        rows.update({k: np.broadcast_to(v, rows["stress"].shape)
                     for k, v in energy_totals.items()})
        return rows

    # --- what the problem hands out ---------------------------------------------------------
    def take_series(self) -> dict:
        """The series columns of every step logged since the last call, in order
        ({column: array}; collective)."""
        self.sync()
        rows, self._rows = self._rows, []
        if not rows:
            return {c: np.empty(0) for c in SERIES_COLUMNS}
        return {c: np.concatenate([r[c] for r in rows]) for c in SERIES_COLUMNS}

    def series_row(self) -> dict:
        """The series row of the last state (collective; valid on every rank).  Does not
        consume the rows that take_series returns."""
        self.sync()
        return {c: float(v[0]) for c, v in self._current_row.items()}

    def output_fields(self) -> dict:
        """The fields of field_names (OUTPUT_FIELDS, and STZ_FIELDS with the transient closure)
        brought up to date; quasi-stationary Lambda = 2 exp(-1/chi) (eq:Lambda_eq)."""
        self.sync()
        if self._stz_index is None:
            self._values["Lambda"][:] = laws.Lambda(self.P, self._values["chi"])
        return self.fields

    def profile(self) -> dict:
        """y and the fields of field_names at the nodes sorted by y (2-D: along the mid-line), on
        every rank."""
        self.output_fields()
        names = self.field_names
        if self._line is not None:
            return self._line.sample({n: self.fields[n] for n in names})
        allv = self._nodes.along(np.vstack([self._values[n][:self._n_q] for n in names]))
        out = {"y": self._nodes.y}
        out.update({n: allv[i] for i, n in enumerate(names)})
        return out

    def checkpoint_state(self, input_nodes: np.ndarray) -> dict:
        """The plastic strain keyed by input node (fem_gouge.checkpoint.Distributed) and the
        energy budget; input_nodes: the input index of each local node of forms.V."""
        from .checkpoint import Distributed
        self.sync()
        return {"plastic_strain": Distributed(input_nodes[self._chi_index // self.bs],
                                              self._values["plastic_strain"].copy()),
                **self.energy.checkpoint_state()}

    def restore_state(self, data: dict, stress: float, fields: np.ndarray):
        """From checkpoint_state() (at this rank's keys), with the restored state."""
        self.energy.restore_state(data)
        self.reset(stress, fields, plastic_strain=data["plastic_strain"])
