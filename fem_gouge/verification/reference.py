"""Independent reference discretisation of the 1-D band problem, used only to check the FE solver.

A finite-volume method of lines on [-L, L] for eq:chidot2, eq:adot3 and eq:sdot2, integrated by
SciPy's ``solve_ivp`` (BDF or Radau) at tight tolerances with an exact sparse Jacobian.  It shares
nothing with the finite-element code except ``fem_gouge.laws`` (every constitutive law is
evaluated there, never rewritten here), the scenario/parameter objects (with eq:x_init,
``InitialChi.profile``) and the complex steps of ``fem_gouge.numerics``.

Discretisation
--------------
Cells.  ``n_cells`` cells with faces y_f = L sinh(g xi)/sinh(g), xi uniform on [-1, 1] and
cosh(g) = ``grading`` = h_edge / h_centre (``grading = 1``: uniform cells).  The map is smooth, so
the scheme stays second order on the graded layout.  The faces are built for y >= 0 and mirrored,
so the layout is exactly symmetric.  Each cell centre is the midpoint of its faces; the unknowns
chi_i, a_i are point values at the centres (the initial chi = chibar + chip sech(k y_i / L) is
sampled there).  The grain size a is an unknown only when kappa0 > 0 (otherwise a = a0).

Diffusion.  With w = a^3 chi, the face flux F = A_f (w_R - w_L) / (y_R - y_L), where A_f is the
harmonic (default) or arithmetic mean of a^2 of the two neighbours; F = 0 at y = +-L (zero flux).
    dchi_i/dt = chi_source(s, chi_i, a_i)
                + D0 gdot_pl(s, chi_i, a_i) / a_i^3 * (F_{i+1/2} - F_{i-1/2}) / h_i
    da_i/dt   = a_rate(s, chi_i, a_i)
    ds/dt     = s_rate(gdot, sum_i h_i gdot_pl_i / (2 L))      (midpoint rule, cell-width weights)

Jacobian.  Exact: the pointwise derivatives of gdot_pl, chi_source and a_rate with respect to
(s, chi, a) by complex step through the vectorised laws (exact to round-off; the laws' branches
use np.where on the real part), the diffusion stencil differentiated by hand.  It is block
tridiagonal in (chi, a) plus one dense row (ds/dt depends on every cell) and one dense column
(every cell depends on s), returned as a scipy.sparse CSC matrix.

Scaling.  The integrator sees u = [chi, a/a0, s/s0] so that one scalar atol fits all entries.

Centre values.  With an odd ``n_cells`` one cell is centred on y = 0 and its value is reported;
with an even ``n_cells`` the two central cells are symmetric about y = 0 and their mean (the
linear interpolant at y = 0) is reported.  The edge value a(+-L) is the linear extrapolation from
the two outermost cells (second order), averaged over the two edges.

Band width.  Full width of {y : gdot_pl(y) > max gdot_pl / 2} for the piecewise linear interpolant
through the cell centres (extended constant to y = +-L); NaN when gdot_pl = 0 everywhere.

Measured (2 cores, BDF, atol = rtol/100, to strain 0.5; errors against n = 1600 at rtol 1e-10;
stress error = max |s - s_ref| / max s_ref over the series, a_c = a(y = 0) at strain 0.3):

    scenario           n    rtol   wall   stress err  a_c err
    disorder-limited   200  1e-6   0.7 s  1.8e-4      1.4e-4
                       400  1e-8   1.7 s  3.0e-6      7.6e-5
                       800  1e-8   2.2 s  2.7e-6      1.2e-5
    diffusion-limited  200  1e-6   0.5 s  2.6e-5      5.5e-6
                       400  1e-8   0.7 s  5.6e-7      2.1e-5
                       800  1e-8   1.0 s  2.8e-7      2.8e-6
a_c converges at order 2.00 in n (rtol 1e-10); at rtol 1e-6 the time error dominates.  At the
paper's D0 = 1 (a ~ 1e-4 m, L = 1 m) the diffusion term changes the stress by ~1e-8 only:
tests that need diffusion to matter raise D0 (e.g. 1e7).

CLI: ``python -m fem_gouge.verification.reference disorder-limited --n-cells 400 --out
ref.json``.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp

from .. import laws
from .. import scenario as scenario_mod
from ..numerics import COMPLEX_STEP, complex_step, complex_step_jacobian
from ..params import ParameterError
from ..widths import level_set_width


# --- grid ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Grid:
    """A symmetric 1-D cell layout on [-L, L]."""
    L: float
    faces: np.ndarray      # n + 1 face positions
    centers: np.ndarray    # n cell centres (face midpoints)
    widths: np.ndarray     # n cell widths h_i
    dists: np.ndarray      # n - 1 centre-to-centre distances across interior faces
    weights: np.ndarray    # h_i / (2 L): quadrature weights of the mean over the layer

    @property
    def n(self) -> int:
        return self.centers.size


def make_grid(L: float, n_cells: int, grading: float = 4.0) -> Grid:
    """Cells fine at y = 0: faces y = L sinh(g xi)/sinh(g), cosh(g) = grading = h_edge/h_centre."""
    if not isinstance(n_cells, (int, np.integer)) or n_cells < 3:
        raise ParameterError(f"n_cells = {n_cells!r}: expected an integer >= 3")
    if not grading >= 1.0:
        raise ParameterError(f"grading = {grading!r}: expected h_edge/h_centre >= 1")
    g = math.acosh(grading)
    # faces with y >= 0 only, then mirrored: the layout is exactly symmetric
    if n_cells % 2 == 0:
        xi = np.arange(n_cells // 2 + 1) / (n_cells / 2)           # 0 .. 1
    else:
        xi = (0.5 + np.arange((n_cells + 1) // 2)) / (n_cells / 2)  # 1/n .. 1
    xi[-1] = 1.0
    pos = L * xi if g == 0.0 else L * np.sinh(g * xi) / math.sinh(g)
    pos[-1] = L
    if n_cells % 2 == 0:
        faces = np.concatenate([-pos[:0:-1], pos])
    else:
        faces = np.concatenate([-pos[::-1], pos])
    centers = 0.5 * (faces[:-1] + faces[1:])
    widths = faces[1:] - faces[:-1]
    # exact mirror symmetry of centres and widths (the sums above are symmetric only to round-off)
    half = n_cells // 2
    centers[:half] = -centers[::-1][:half]
    if n_cells % 2 == 1:
        centers[half] = 0.0
    widths[:half] = widths[::-1][:half]
    dists = np.diff(centers)
    return Grid(L=L, faces=faces, centers=centers, widths=widths, dists=dists,
                weights=widths / (2.0 * L))


# --- the semi-discrete system --------------------------------------------------------------------
class BandSystem:
    """The FV method of lines: rhs(t, u), jac(t, u), sparsity(), initial_state()."""

    def __init__(self, scn, grid: Grid, face_mean: str = "harmonic"):
        if face_mean not in ("harmonic", "arithmetic"):
            raise ParameterError(f"face_mean = {face_mean!r}: expected 'harmonic' or 'arithmetic'")
        self.scn, self.P, self.grid, self.face_mean = scn, scn.params, grid, face_mean
        self.gdot = scn.loading.gdot
        self.n = grid.n
        self.with_a = self.P.kappa0 > 0.0
        n = self.n
        self.size = (2 * n if self.with_a else n) + 1
        self.scale = np.concatenate([np.ones(n), np.full(n if self.with_a else 0, self.P.a0),
                                     [self.P.s0]])

    # layout u = [chi (n), a/a0 (n, when kappa0 > 0), s/s0]
    def unpack(self, u):
        n = self.n
        chi = u[:n]
        a = u[n:2 * n] * self.P.a0 if self.with_a else np.full(n, self.P.a0)
        return u[-1] * self.P.s0, chi, a

    def pack(self, s, chi, a) -> np.ndarray:
        parts = [np.asarray(chi, float)]
        if self.with_a:
            parts.append(np.asarray(a, float) / self.P.a0)
        parts.append([s / self.P.s0])
        return np.concatenate(parts)

    def initial_state(self) -> np.ndarray:
        chi = self.scn.initial.profile(self.grid.centers, self.grid.L)
        return self.pack(self.scn.loading.s_init, chi, np.full(self.n, self.P.a0))

    # face means of a^2 and their partial derivatives with respect to x = a_L^2 and y = a_R^2
    def _face(self, a):
        x, y = a[:-1] ** 2, a[1:] ** 2
        if self.face_mean == "arithmetic":
            return 0.5 * (x + y), np.full_like(x, 0.5), np.full_like(y, 0.5)
        ssum = x + y
        return 2.0 * x * y / ssum, 2.0 * y * y / ssum ** 2, 2.0 * x * x / ssum ** 2

    def _stencil(self, chi, a):
        """w = a^3 chi, face gradients, face coefficients, fluxes and the divergence."""
        gr = self.grid
        w = a ** 3 * chi
        grad = np.diff(w) / gr.dists
        A, Ax, Ay = self._face(a)
        F = np.concatenate([[0.0], A * grad, [0.0]])
        div = np.diff(F) / gr.widths
        return w, grad, A, Ax, Ay, div

    def pointwise(self, s, chi, a):
        P = self.P
        return (laws.gdot_pl(P, s, chi, a), laws.chi_source(P, s, chi, a),
                laws.a_rate(P, s, chi, a))

    def rates(self, s, chi, a):
        """Physical rates (dchi/dt, da/dt, ds/dt) and gdot_pl, all arrays."""
        g, src, arate = self.pointwise(s, chi, a)
        div = self._stencil(chi, a)[-1]
        chidot = src + self.P.D0 * g / a ** 3 * div
        sdot = laws.s_rate(self.P, self.gdot, float(np.dot(self.grid.weights, g)))
        return chidot, arate, sdot, g

    def rhs(self, t, u):
        # an unphysical Newton iterate (a < 0) gives NaN, which fails that Newton solve and makes
        # the integrator shrink its step: no warning for it
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            chidot, adot, sdot, _ = self.rates(*self.unpack(u))
        parts = [chidot]
        if self.with_a:
            parts.append(adot / self.P.a0)
        parts.append([sdot / self.P.s0])
        return np.concatenate(parts)

    def pointwise_derivatives(self, s, chi, a):
        """d(gdot_pl, chi_source, a_rate)/d(s, chi, a) by complex steps (numerics.complex_step,
        relative steps, s's at least COMPLEX_STEP s0): {"s"|"chi"|"a": 3 arrays of chi's shape}."""
        laws_of = lambda s_, chi_, a_: np.stack([np.broadcast_to(v, np.shape(chi))
                                                 for v in self.pointwise(s_, chi_, a_)])
        # the arguments not stepped enter as complex too: the three steps evaluate each law in
        # the same (complex) arithmetic, whose real part can differ from real arithmetic's in the
        # last bit
        sc, cc, ac = s + 0j, chi + 0j, a + 0j
        steps = dict(s=(lambda x: laws_of(x, cc, ac), s, COMPLEX_STEP * max(abs(s), self.P.s0)),
                     chi=(lambda x: laws_of(sc, x, ac), chi, COMPLEX_STEP * np.abs(chi)),
                     a=(lambda x: laws_of(sc, cc, x), a, COMPLEX_STEP * np.abs(a)))
        return {name: tuple(complex_step(f, x, h)) for name, (f, x, h) in steps.items()}

    def jacobian_physical(self, s, chi, a):
        """The Jacobian of (dchi/dt, da/dt, ds/dt) with respect to (chi, a, s), physical units,
        as a dict of blocks: cc, ca, cs, ac, aa, as, sc, sa, ss (diagonals/rows/columns)."""
        P, gr, n = self.P, self.grid, self.n
        d = self.pointwise_derivatives(s, chi, a)
        g_s, src_s, ar_s = d["s"]
        g_c, src_c, ar_c = d["chi"]
        g_a, src_a, ar_a = d["a"]
        g = laws.gdot_pl(P, s, chi, a) * np.ones(n)
        w, grad, A, Ax, Ay, div = self._stencil(chi, a)
        pre = P.D0 * g / a ** 3                       # prefactor of the divergence
        pre_c = P.D0 * g_c / a ** 3
        pre_a = P.D0 * (g_a / a ** 3 - 3.0 * g / a ** 4)
        pre_s = P.D0 * g_s / a ** 3
        cond = A / gr.dists                           # dF_k/dw_{k+1} = -dF_k/dw_k
        dF_dL = Ax * 2.0 * a[:-1] * grad              # dF_k/da_k through A_k
        dF_dR = Ay * 2.0 * a[1:] * grad               # dF_k/da_{k+1} through A_k
        h = gr.widths
        cond_right = np.concatenate([cond, [0.0]])    # face to the right of cell i
        cond_left = np.concatenate([[0.0], cond])     # face to the left of cell i
        dw_dc = a ** 3
        dw_da = 3.0 * a ** 2 * chi
        # d div_i / d w_j: diagonal -(c_R + c_L)/h_i, upper c_i/h_i, lower c_{i-1}/h_i
        ddiv_diag = -(cond_right + cond_left) / h
        ddiv_up = cond / h[:-1]
        ddiv_lo = cond / h[1:]
        # d div_i / d a_j through the face coefficients
        dA_diag = (np.concatenate([dF_dL, [0.0]]) - np.concatenate([[0.0], dF_dR])) / h
        dA_up = dF_dR / h[:-1]
        dA_lo = -dF_dL / h[1:]
        blocks = dict(
            cc=(src_c + pre_c * div + pre * ddiv_diag * dw_dc,
                pre[:-1] * ddiv_up * dw_dc[1:],
                pre[1:] * ddiv_lo * dw_dc[:-1]),
            ca=(src_a + pre_a * div + pre * (ddiv_diag * dw_da + dA_diag),
                pre[:-1] * (ddiv_up * dw_da[1:] + dA_up),
                pre[1:] * (ddiv_lo * dw_da[:-1] + dA_lo)),
            cs=src_s + pre_s * div,
            ac=ar_c, aa=ar_a, as_=ar_s,
            sc=-P.G * gr.weights * g_c,
            sa=-P.G * gr.weights * g_a,
            ss=-P.G * float(np.dot(gr.weights, g_s)),
        )
        return blocks

    def jac(self, t, u):
        """Exact Jacobian of rhs (scaled variables), scipy.sparse CSC."""
        s, chi, a = self.unpack(u)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            b = self.jacobian_physical(s, chi, a)
        n = self.n
        tri = lambda dg, up, lo: sp.diags([lo, dg, up], [-1, 0, 1], shape=(n, n), format="csr")
        col = lambda v: sp.csr_matrix(np.asarray(v).reshape(-1, 1))
        row = lambda v: sp.csr_matrix(np.asarray(v).reshape(1, -1))
        if self.with_a:
            rows = [[tri(*b["cc"]), tri(*b["ca"]), col(b["cs"])],
                    [sp.diags(b["ac"], format="csr"), sp.diags(b["aa"], format="csr"), col(b["as_"])],
                    [row(b["sc"]), row(b["sa"]), sp.csr_matrix([[b["ss"]]])]]
        else:
            rows = [[tri(*b["cc"]), col(b["cs"])],
                    [row(b["sc"]), sp.csr_matrix([[b["ss"]]])]]
        J = sp.bmat(rows, format="csc")
        # scaled variables: J~_ij = J_ij scale_j / scale_i
        S = self.scale
        return (sp.diags(1.0 / S) @ J @ sp.diags(S)).tocsc()

    def sparsity(self) -> sp.csc_matrix:
        """The structural pattern of jac (for solve_ivp's jac_sparsity, finite-difference mode)."""
        n = self.n
        tri = sp.diags([np.ones(n - 1), np.ones(n), np.ones(n - 1)], [-1, 0, 1], shape=(n, n))
        one_c, one_r = sp.csr_matrix(np.ones((n, 1))), sp.csr_matrix(np.ones((1, n)))
        if self.with_a:
            rows = [[tri, tri, one_c], [sp.identity(n), sp.identity(n), one_c],
                    [one_r, one_r, sp.csr_matrix([[1.0]])]]
        else:
            rows = [[tri, one_c], [one_r, sp.csr_matrix([[1.0]])]]
        return sp.bmat(rows, format="csc")


# --- diagnostics ---------------------------------------------------------------------------------
def center_value(grid: Grid, v: np.ndarray) -> float:
    """v at y = 0: the central cell (odd n) or the mean of the two central cells (even n)."""
    n = grid.n
    return float(v[n // 2]) if n % 2 else float(0.5 * (v[n // 2 - 1] + v[n // 2]))


def edge_value(grid: Grid, v: np.ndarray) -> float:
    """v at y = +-L by linear extrapolation from the two outermost cells, mean of both edges."""
    y, L = grid.centers, grid.L
    right = v[-1] + (v[-1] - v[-2]) * (L - y[-1]) / (y[-1] - y[-2])
    left = v[0] + (v[0] - v[1]) * (y[0] + L) / (y[1] - y[0])
    return float(0.5 * (left + right))


def half_max_width(y: np.ndarray, v: np.ndarray, L: float) -> float:
    """Measure of {v > max(v)/2} for the piecewise linear interpolant of v at nodes y (sorted),
    extended constant to [-L, L].  NaN if max(v) <= 0."""
    vmax = float(np.max(v))
    if not vmax > 0.0:
        return math.nan
    return level_set_width(np.concatenate([[-L], y, [L]]),
                           np.concatenate([[v[0]], v, [v[-1]]]), 0.5 * vmax)


def richardson(values_h, values_h2, order: float, ratio: float = 2.0):
    """Richardson extrapolation from two resolutions h and h/ratio of a quantity with error
    C h^order.  Returns (extrapolated value, error estimate of the fine value values_h2), i.e.
    v* = v_h2 + (v_h2 - v_h)/(ratio^order - 1) and err(v_h2) = v* - v_h2.  Arrays work."""
    vh, vh2 = np.asarray(values_h, float), np.asarray(values_h2, float)
    corr = (vh2 - vh) / (ratio ** order - 1.0)
    return vh2 + corr, corr


def observed_order(values_h, values_h2, values_h4, ratio: float = 2.0):
    """Observed order of convergence from three resolutions h, h/ratio, h/ratio^2."""
    vh, vh2, vh4 = (np.asarray(v, float) for v in (values_h, values_h2, values_h4))
    return np.log(np.abs(vh - vh2) / np.abs(vh2 - vh4)) / np.log(ratio)


# --- solvers -------------------------------------------------------------------------------------
@dataclass
class ReferenceResult:
    """Series at the output strains, profiles at the requested strains, solver statistics."""
    scenario: str
    n_cells: int
    grading: float
    rtol: float
    atol: float
    method: str
    strain: np.ndarray
    stress: np.ndarray
    chi_center: np.ndarray
    a_center: np.ndarray
    a_edge: np.ndarray
    band_width: np.ndarray
    gdot_pl_center: np.ndarray
    mean_gdot_pl: np.ndarray
    profiles: dict = field(default_factory=dict)   # strain -> dict(y, chi, a, gdot_pl) arrays
    wall_time: float = 0.0
    nfev: int = 0
    njev: int = 0
    nlu: int = 0
    success: bool = True
    message: str = ""

    def at(self, strain: float, name: str = "stress") -> float:
        """A series interpolated linearly at one strain."""
        return float(np.interp(strain, self.strain, getattr(self, name)))

    def to_dict(self) -> dict:
        conv = lambda v: v.tolist() if isinstance(v, np.ndarray) else v
        out = {k: conv(v) for k, v in self.__dict__.items() if k != "profiles"}
        out["profiles"] = {f"{k:g}": {n: conv(v) for n, v in p.items()}
                           for k, p in self.profiles.items()}
        return out


def _time_grid(end_strain, strains, profile_strains, n_out=501):
    base = np.linspace(0.0, end_strain, n_out) if strains is None else np.asarray(strains, float)
    allg = np.unique(np.concatenate([base, np.asarray(profile_strains, float)]))
    if allg.size == 0 or allg[0] < 0 or allg[-1] > end_strain * (1 + 1e-12):
        raise ParameterError("output strains must lie in [0, end_strain]")
    return base, allg


def solve_reference(scn, n_cells: int = 400, grading: float = 4.0, rtol: float = 1e-8,
                    atol: float = 1e-10, method: str = "BDF", strains=None, profile_strains=None,
                    end_strain: float | None = None, face_mean: str = "harmonic",
                    jac: str = "analytic", max_step: float = math.inf) -> ReferenceResult:
    """Solve the 1-D band problem of scenario `scn` by the FV method of lines.

    strains: output strains of the series (default 501 points on [0, end_strain]);
    profile_strains: strains of the stored profiles (default scn.output.profiles up to end_strain);
    end_strain: default max(strains) if given, else scn.loading.end_strain;
    atol: absolute tolerance on the scaled unknowns (chi, a/a0, s/s0);
    jac: 'analytic' (exact sparse Jacobian) or 'fd' (SciPy's finite differences on the sparsity).
    """
    if method not in ("BDF", "Radau"):
        raise ParameterError(f"method = {method!r}: expected 'BDF' or 'Radau'")
    if jac not in ("analytic", "fd"):
        raise ParameterError(f"jac = {jac!r}: expected 'analytic' or 'fd'")
    if end_strain is None:
        end_strain = float(np.max(strains)) if strains is not None else scn.loading.end_strain
    if profile_strains is None:   # the scenario's, up to this run's end (as fem_gouge.runner)
        profile_strains = tuple(p for p in scn.output.profiles if p <= end_strain)
    base, allg = _time_grid(end_strain, strains, profile_strains)
    grid = make_grid(scn.mesh.L, n_cells, grading)
    sys_ = BandSystem(scn, grid, face_mean)
    gdot = scn.loading.gdot
    kw = dict(jac=sys_.jac) if jac == "analytic" else dict(jac_sparsity=sys_.sparsity())
    t0 = time.perf_counter()
    sol = solve_ivp(sys_.rhs, (0.0, end_strain / gdot), sys_.initial_state(), method=method,
                    t_eval=allg / gdot, rtol=rtol, atol=atol, max_step=max_step, **kw)
    wall = time.perf_counter() - t0
    m = sol.y.shape[1]
    series = {k: np.full(m, np.nan) for k in ("stress", "chi_center", "a_center", "a_edge",
                                              "band_width", "gdot_pl_center", "mean_gdot_pl")}
    profiles = {}
    prof_set = {float(x) for x in profile_strains}
    for j in range(m):
        s, chi, a = sys_.unpack(sol.y[:, j])
        g = laws.gdot_pl(scn.params, s, chi, a) * np.ones(grid.n)
        series["stress"][j] = s
        series["chi_center"][j] = center_value(grid, chi)
        series["a_center"][j] = center_value(grid, a)
        series["a_edge"][j] = edge_value(grid, a)
        series["band_width"][j] = half_max_width(grid.centers, g, grid.L)
        series["gdot_pl_center"][j] = center_value(grid, g)
        series["mean_gdot_pl"][j] = float(np.dot(grid.weights, g))
        gam = float(allg[j])
        for ps in prof_set:
            if abs(ps - gam) <= 1e-12 * max(1.0, abs(ps)):
                profiles[ps] = dict(y=grid.centers.copy(), chi=chi.copy(), a=a.copy(),
                                    gdot_pl=g.copy())
    keep = np.isin(allg[:m], base)
    return ReferenceResult(
        scenario=scn.name, n_cells=n_cells, grading=grading, rtol=rtol, atol=atol, method=method,
        strain=allg[:m][keep], **{k: v[keep] for k, v in series.items()}, profiles=profiles,
        wall_time=wall, nfev=int(sol.nfev), njev=int(sol.njev), nlu=int(sol.nlu),
        success=bool(sol.success), message=str(sol.message))


@dataclass
class HomogeneousResult:
    strain: np.ndarray
    stress: np.ndarray
    chi: np.ndarray
    a: np.ndarray
    wall_time: float = 0.0
    nfev: int = 0


def solve_homogeneous(scn, rtol: float = 1e-10, atol: float = 1e-12, method: str = "BDF",
                      strains=None, end_strain: float | None = None,
                      chi0: float | None = None) -> HomogeneousResult:
    """The 0-D ODE ds/dt = G (gdot - gdot_pl), dchi/dt = chi_source, da/dt = a_rate, directly
    (scaled as [chi, a/a0, s/s0]; dense 3 x 3 Jacobian by complex step).  chi0 defaults to
    scn.initial.chibar, the homogeneous initial state (chip = 0)."""
    P, gdot = scn.params, scn.loading.gdot
    if end_strain is None:
        end_strain = float(np.max(strains)) if strains is not None else scn.loading.end_strain
    base = np.linspace(0.0, end_strain, 501) if strains is None else np.asarray(strains, float)
    chi0 = scn.initial.chibar if chi0 is None else chi0
    scale = np.array([1.0, P.a0, P.s0])

    def f(t, u):
        chi, a, s = u * scale
        return np.array([laws.chi_source(P, s, chi, a), laws.a_rate(P, s, chi, a),
                         laws.s_rate(P, gdot, laws.gdot_pl(P, s, chi, a))]) / scale

    def jac(t, u):   # steps relative to the scaled unknowns, at least COMPLEX_STEP
        return complex_step_jacobian(lambda v: f(t, v), u, floor=1.0)

    u0 = np.array([chi0, 1.0, scn.loading.s_init / P.s0])
    t0 = time.perf_counter()
    sol = solve_ivp(f, (0.0, end_strain / gdot), u0, method=method, t_eval=base / gdot,
                    rtol=rtol, atol=atol, jac=jac)
    wall = time.perf_counter() - t0
    y = sol.y * scale[:, None]
    return HomogeneousResult(strain=base[:y.shape[1]], stress=y[2], chi=y[0], a=y[1],
                             wall_time=wall, nfev=int(sol.nfev))


# --- studies -------------------------------------------------------------------------------------
def convergence_table(scn, n_list=(200, 400, 800), rtols=(1e-6, 1e-8), at_strain: float = 0.3,
                      end_strain: float | None = None, method: str = "BDF", grading: float = 4.0,
                      ref: ReferenceResult | None = None, log=None) -> list[dict]:
    """Runs at each (n_cells, rtol); errors against `ref` (default: the finest n at the
    tightest rtol of this table): stress max error / max stress over the common strains, a_center
    at `at_strain` and its relative error."""
    runs = {}
    for n in n_list:
        for rt in rtols:
            r = solve_reference(scn, n_cells=n, rtol=rt, atol=rt * 1e-2, method=method,
                                grading=grading, end_strain=end_strain)
            runs[(n, rt)] = r
            if log:
                log(f"n={n} rtol={rt:g}: {r.wall_time:.1f} s, nfev={r.nfev}, njev={r.njev}, "
                    f"nlu={r.nlu}, {r.message}")
    if ref is None:
        ref = runs[(max(n_list), min(rtols))]
    a_ref = ref.at(at_strain, "a_center")
    rows = []
    for (n, rt), r in runs.items():
        s_err = float(np.max(np.abs(np.interp(ref.strain, r.strain, r.stress) - ref.stress))
                      / np.max(np.abs(ref.stress)))
        a_c = r.at(at_strain, "a_center")
        rows.append(dict(n_cells=n, rtol=rt, wall_time=r.wall_time, nfev=r.nfev, njev=r.njev,
                         nlu=r.nlu, stress_max_rel_err=s_err, a_center=a_c,
                         a_center_rel_err=abs(a_c - a_ref) / abs(a_ref),
                         band_width=r.at(at_strain, "band_width"),
                         peak_stress=float(np.max(r.stress))))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fem_gouge.verification.reference",
                                 description="FV method-of-lines reference solution (JSON series)")
    ap.add_argument("scenario", help="built-in scenario name or TOML path")
    ap.add_argument("--n-cells", type=int, default=400)
    ap.add_argument("--grading", type=float, default=4.0)
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--atol", type=float, default=1e-10)
    ap.add_argument("--method", default="BDF", choices=("BDF", "Radau"))
    ap.add_argument("--face-mean", default="harmonic", choices=("harmonic", "arithmetic"))
    ap.add_argument("--end-strain", type=float, default=None)
    ap.add_argument("--n-out", type=int, default=501, help="number of output strains")
    ap.add_argument("--profiles", default="", help="comma-separated profile strains")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="scenario option, e.g. --set kappa0=0")
    ap.add_argument("--out", default=None, help="JSON file (default: stdout summary only)")
    args = ap.parse_args(argv)
    try:
        scn = scenario_mod.load(args.scenario)
        changes = scenario_mod.parse_overrides(args.set)
        if changes:
            scn = scn.with_options(**changes)
        end = args.end_strain if args.end_strain is not None else scn.loading.end_strain
        prof = tuple(float(x) for x in args.profiles.split(",") if x.strip())
        res = solve_reference(scn, n_cells=args.n_cells, grading=args.grading, rtol=args.rtol,
                              atol=args.atol, method=args.method, face_mean=args.face_mean,
                              strains=np.linspace(0.0, end, args.n_out), profile_strains=prof)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{scn.name}: n_cells={res.n_cells} rtol={res.rtol:g} {res.method}: "
          f"{res.wall_time:.1f} s, nfev={res.nfev}, njev={res.njev}, nlu={res.nlu}; "
          f"peak stress {np.max(res.stress) / 1e6:.4f} MPa; {res.message}")
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(res.to_dict(), fh)
    return 0 if res.success else 1


if __name__ == "__main__":
    sys.exit(main())
