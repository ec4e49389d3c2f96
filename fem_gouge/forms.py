"""UFL residuals of one implicit step of the band problem (Sec. IX):
chi (eq:chidot2), a (eq:adot3) and the uniform stress s (eq:sdot2).  Every constitutive law comes
from fem_gouge.laws; this module only discretises.  Dimension independent: the forms use
grad/dot only, so the same code runs on an interval and on a 2-D layer.

Unknowns
    chi   P1 field                               (always)
    a     P1 field, blocked with chi per node    (only when evolving: by default kappa0 > 0;
                                                  otherwise a = a0, a Constant, no unknown)
    Lambda, mu  P1 fields, blocked per node after chi (and a): the STZ density and
          mu = atanh(m) (eq:Lambda, eq:m; only with closure = 'transient', fem_gouge.laws)
    s     one global scalar (a fem.Constant wrapped in a ufl.variable, so that the s-column of
          the Jacobian is ufl.diff of the integrands w.r.t. it)

One step solves (u - base)/h = f(u) for the state u at the end of the step: backward Euler has
base = u_n and h = dt; variable-step BDF2 uses the same solve with the base and h of
fem_gouge.stepping.  Below chi_n, a_n, s_n denote the base and dt denotes h (the Functions
u_n and Constants s_n, dt of BandForms).  Residuals, with dx_v the vertex ("lumped") rule and
dx_d a fixed Gauss rule:

    R_chi[v] = int [(chi - chi_n)/dt - chi_source(s, chi, a)] v dx_v
             + int D0 a^2 grad(a^3 chi) . grad(gdot_pl v / a^3) dx_d
    R_a[v]   = int [(a - a_n)/dt - a_rate(s, chi, a)] v dx_v
    R_L[v]   = int [(Lambda - Lambda_n)/dt - Lambda_rate] v dx_v,   R_mu likewise (mu_rate)
    R_s      = (s - s_n)/dt - s_rate(gdot, <gdot_pl>),   <gdot_pl> = int gdot_pl dx_v / int 1 dx_v

The diffusion term of eq:chidot2, D0 gdot_pl/a^3 div(a^2 grad(a^3 chi)), is integrated by parts
against w = gdot_pl v / a^3 with zero flux a^2 grad(a^3 chi) . n = 0 on the whole boundary.
With the vertex rule each node of the a equation is exactly the 0-D grain-size law, the chi
time and source terms are lumped (and every node of the Lambda and mu equations is the 0-D
law too) (robust with the exponentially stiff source; chi stays
positive), and the domain mean <gdot_pl> uses the same vertex rule as the chi source (so a
spatially uniform state reproduces the 0-D problem exactly).  The diffusion term uses a fixed
Gauss degree (default 2) so that UFL never estimates a huge degree from exp().  With D0 = 0 no
diffusion integral is built at all.

Runtime constants (`runtime=`, what fem_gouge.batch uses).  By default every parameter enters the
UFL as a Python float, so forms of two parameter sets differ and each is JIT-compiled anew.  The
parameters named in `runtime` (a subset of RUNTIME_PARAMS) enter instead as dolfinx Constants:
the forms of any values then have one signature, compile once and come from the JIT cache for
the next parameter set.  The generated code reads the value from the Constant where the default
forms have the literal; the operations are the same, and the series of the band scenarios came
out bitwise equal to the default forms' (tests/test_batch.py compares them).
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from types import SimpleNamespace

import numpy as np
import ufl
from mpi4py import MPI

from . import compat, laws, periodic
from .mesh import y_axis
from .numerics import complex_step
from .params import Params, ParameterError

DIFFUSION_DEGREE = 2
# Params fields that may enter the forms as Constants: those the laws only multiply, divide and
# compare inside UFL.  Not p and rho_G (tau(a) takes np.sqrt of them), rho (a Python branch on
# rho == 0) or the vft_* constants (np.log).  kappa0 and D0 also decide what is built
# (evolve_a, the diffusion integral), from their float values.
RUNTIME_PARAMS = ("kappa0", "R0", "c0", "chi_hat0", "eps0", "eps_Z", "s0", "gamma_G", "E", "D0")


def chi_rate_strong(P: Params, s, chi, a, stz=None):
    """Right-hand side of eq:chidot2 in strong form (for manufactured solutions):
    chi_source + D0 gdot_pl / a^3 div(a^2 grad(a^3 chi)), all arguments UFL (stz: the transient
    closure's (Lambda, mu), fem_gouge.laws)."""
    g = laws.gdot_pl(P, s, chi, a, stz)
    rate = laws.chi_source(P, s, chi, a, stz)
    if P.D0 > 0:
        a3 = a * a * a
        rate = rate + g / a3 * ufl.div(laws.diffusivity_chi(P, a) * ufl.grad(a3 * chi))
    return rate


@dataclass(frozen=True)
class Scales:
    """Characteristic sizes used to make the Newton unknowns and residuals dimensionless."""
    chi: float
    a: float
    s: float
    Lambda: float       # 2 exp(-1/chi_hat0), the steady STZ density (closure = 'transient')
    mu: float = 1.0     # atanh(m): O(1) in flow

    @classmethod
    def of(cls, P: Params):
        return cls(chi=P.chi_hat0, a=P.a0, s=P.s0, Lambda=float(laws.Lambda(P, P.chi_hat0)))


@dataclass(frozen=True)
class RowLayout:
    """What the solver needs to know of each locally owned field row (and unknown) of a forms
    object (its row_layout()): the scale of the unknown (Newton works on u / scale), the weight
    of the residual row (the row is dt R_i / (weight_i scale_i): the lumped mass of a lumped
    row), and optionally
    positive    indices of the unknowns that must stay > 0 (None: all of them; chi and a)
    algebraic   indices of rows without a time term (0 = R_i(u), e.g. equilibrium); all others
                read (u_i - base_i)/h = f_i(u), whose Jacobian is the identity in scaled units
    driven      indices of rows replaced by (u_i - base_i)/h = driven_rate_i (boundary data
                given as a rate, so that every BDF integrates it exactly when it is constant)
    elliptic    indices of the unknowns of an elliptic block (the elastic layer's w, its
                equilibrium and driven rows): the split of the 'krylov' solver that gets AMG
                (fem_gouge.solver.BorderedSolver.index_sets); None: no such block
    flux_blocks (n, k) indices: the unknowns through which the elliptic rows see the others,
                in blocks coupled only among themselves in their own rows' time and flow terms
                (the elastic layer's gamma_pl of each cell); the Schur preconditioner on the
                elliptic block inverts these diagonal blocks exactly (needed with elliptic)
    periodic    (slaves, masters): global indices (the solver's numbering of the field rows,
                the same on every rank) of the unknowns tied u_slave = u_master by periodic
                ends, all pairs on every rank (fem_gouge.periodic); None: no such pairs
    """
    scale: np.ndarray
    weight: np.ndarray
    positive: np.ndarray | None = None
    algebraic: np.ndarray | None = None
    driven: np.ndarray | None = None
    driven_rate: np.ndarray | None = None
    elliptic: np.ndarray | None = None
    flux_blocks: np.ndarray | None = None
    periodic: tuple | None = None

    @classmethod
    def blocked(cls, component_scales, lumped_mass: np.ndarray, component_positive=None):
        """Every row lumped: P1 fields blocked per node with these component scales (a band's
        chi, a, and with the transient closure Lambda, mu), the components flagged in
        component_positive (default: all) positive."""
        comp = np.asarray(component_scales, dtype=float)
        nodes = len(lumped_mass) // len(comp)
        positive = None
        if component_positive is not None and not all(component_positive):
            positive = np.flatnonzero(np.tile(np.asarray(component_positive, dtype=bool), nodes))
        return cls(scale=np.tile(comp, nodes), weight=lumped_mass, positive=positive)



class BandForms:
    """The fields, constants and UFL forms of one implicit step (u - base)/h = f(u) on `mesh`.

    P             Params
    gdot          imposed strain rate (1/s)
    evolve_a      a is an unknown (default: P.kappa0 > 0)
    a_given       UFL expression for a when it is not evolved (default Constant a0)
    evolve_s      s is an unknown (default True; False freezes s, e.g. for manufactured solutions)
    extra         {component: UFL source} added to those equations (manufactured solutions),
                  vertex rule
    diffusion_degree  Gauss degree of the diffusion integral
    runtime       names of RUNTIME_PARAMS that enter the forms as Constants (see module)

    Attributes used by the solver and the problems: V, u (the new state), u_n (the base of the
    step; Functions on V), components (names of the blocked fields, in order), positive (which
    of them must stay positive), s, s_n, dt (Constants: new stress, its base, h), chi, a, stz
    (UFL, at the new state; stz = (Lambda, mu) or None), F, J (field residual and Jacobian), and
    when evolve_s: F_ds (dR_fields/ds, linear), G (int gdot_pl dx_v), G_du (linear), G_ds
    (functional); lumped_mass (int v_i dx_v per owned row of V), volume (int 1 dx_v,
    allreduced); jacobian_pattern (None: every field couples to every other, the layout
    dolfinx preallocates).
    """
    jacobian_pattern = None

    def __init__(self, P: Params, mesh, gdot: float, *, evolve_a: bool | None = None,
                 a_given=None, evolve_s: bool = True, extra=None,
                 diffusion_degree: int = DIFFUSION_DEGREE, runtime=()):
        self.P, self.mesh, self.gdot = P, mesh, float(gdot)
        self.comm = compat.mesh_comm(mesh)
        self.evolve_a = (P.kappa0 > 0) if evolve_a is None else bool(evolve_a)
        if self.evolve_a and a_given is not None:
            raise ParameterError("a_given only applies when a is not evolved")
        if diffusion_degree < 1:
            raise ParameterError(f"diffusion_degree = {diffusion_degree}: must be >= 1")
        self.evolve_s = bool(evolve_s)
        self.scales = Scales.of(P)
        self.transient = P.closure == "transient"
        self.components = ("chi",) + (("a",) if self.evolve_a else ()) \
            + (("Lambda", "mu") if self.transient else ())
        self.positive = tuple(c != "mu" for c in self.components)    # admissible iterates
        self.V = compat.p1_space(mesh, len(self.components))
        self.u = compat.function(self.V, "u")
        self.u_n = compat.function(self.V, "u_n")
        self.s = compat.constant(mesh, 0.0)
        self.s_n = compat.constant(mesh, 0.0)
        self.dt = compat.constant(mesh, 1.0)
        self.y = ufl.SpatialCoordinate(mesh)[y_axis(mesh)]
        unknown = sorted(set(runtime) - set(RUNTIME_PARAMS))
        if unknown:
            raise ParameterError(f"runtime = {', '.join(unknown)}: only {', '.join(RUNTIME_PARAMS)} "
                                 "can enter the forms as Constants")
        self.runtime = {name: compat.constant(mesh, getattr(P, name)) for name in runtime}
        Pu = _with_constants(P, self.runtime)      # the parameters as the UFL sees them

        v = ufl.TestFunction(self.V)
        if len(self.components) > 1:
            comp = {c: (self.u[i], self.u_n[i], v[i]) for i, c in enumerate(self.components)}
            chi, chi_n, v_chi = comp["chi"]
        else:
            chi, chi_n, v_chi = self.u, self.u_n, v
        if self.evolve_a:
            a, a_n, v_a = comp["a"]
        else:
            a = a_n = compat.constant(mesh, P.a0) if a_given is None else a_given
        stz = (comp["Lambda"][0], comp["mu"][0]) if self.transient else None
        self.chi, self.a, self.chi_n, self.a_n, self.stz = chi, a, chi_n, a_n, stz
        self.dx_v = compat.vertex_measure(mesh)
        self.dx_d = compat.gauss_measure(mesh, diffusion_degree)
        dt = self.dt

        # Residual integrands in terms of S = variable(s), so that d/ds is ufl.diff.
        S = self.s_var = ufl.variable(self.s)
        g = laws.gdot_pl(Pu, S, chi, a, stz)
        lumped = ((chi - chi_n) / dt - laws.chi_source(Pu, S, chi, a, stz)) * v_chi
        if self.evolve_a:
            lumped = lumped + ((a - a_n) / dt - laws.a_rate(Pu, S, chi, a, stz)) * v_a
        if self.transient:
            for name, rate in (("Lambda", laws.Lambda_rate), ("mu", laws.mu_rate)):
                x, x_n, v_x = comp[name]
                lumped = lumped + ((x - x_n) / dt - rate(Pu, S, chi, a, stz)) * v_x
        for name, source in (extra or {}).items():
            if name not in self.components:
                raise ParameterError(f"extra source for {name!r}: not one of the unknowns "
                                     f"{self.components}")
            lumped = lumped - source * (comp[name][2] if len(self.components) > 1 else v)
        diffusion = None
        if P.D0 > 0:
            a3 = a * a * a           # products, not a**3: the kernels then call pow() nowhere
            diffusion = ufl.dot(laws.diffusivity_chi(Pu, a) * ufl.grad(a3 * chi),
                                ufl.grad(g * v_chi / a3))
        F = lumped * self.dx_v
        if diffusion is not None:
            F = F + diffusion * self.dx_d
        self.F = F
        self.J = ufl.derivative(F, self.u, ufl.TrialFunction(self.V))
        if self.evolve_s:
            F_ds = ufl.diff(lumped, S) * self.dx_v
            if diffusion is not None:
                F_ds = F_ds + ufl.diff(diffusion, S) * self.dx_d
            self.F_ds = F_ds
            self.G = g * self.dx_v
            self.G_du = ufl.derivative(self.G, self.u, v)
            self.G_ds = ufl.diff(g, S) * self.dx_v

        # lumped mass int v_i dx_v of each owned field row, and |Omega| from it
        mass = compat.form(sum(v[i] for i in range(len(self.components))) * self.dx_v
                            if len(self.components) > 1 else v * self.dx_v)
        b = compat.create_vector(mass)
        compat.assemble_vector_into(b, mass)
        bs = len(self.components)
        self.lumped_mass = b.array_r[:compat.owned_nodes(self.V) * bs].copy()
        self.volume = self.comm.allreduce(float(self.lumped_mass[0::bs].sum()), op=MPI.SUM)

    def row_layout(self) -> RowLayout:
        """Every row lumped, each component scaled by its Scales entry (chi_hat0, a0; Lambda's
        steady value and 1 for mu), all but mu positive."""
        return RowLayout.blocked([getattr(self.scales, c) for c in self.components],
                                 self.lumped_mass, self.positive)

    # --- the stress equation (a scalar; pieces assembled by the solver) -----------------------
    def s_residual(self, mean_gdot_pl: float, s: float) -> float:
        """R_s = (s - s_n)/dt - s_rate(gdot, <gdot_pl>) (eq:sdot2)."""
        dt = compat.constant_value(self.dt)
        return (s - compat.constant_value(self.s_n)) / dt - laws.s_rate(self.P, self.gdot,
                                                                           mean_gdot_pl)

    def ds_rate_dmean(self, mean_gdot_pl: float) -> float:
        """d s_rate / d <gdot_pl> by a complex step (exact for the affine eq:sdot2)."""
        h = 1e-20 * max(1.0, abs(mean_gdot_pl))
        return float(complex_step(lambda g: laws.s_rate(self.P, self.gdot, g), mean_gdot_pl, h))


def _with_constants(P: Params, constants: dict):
    """P with the fields in constants replaced by those (UFL) values, for the laws; P itself
    when there are none (the default forms: floats only)."""
    if not constants:
        return P
    view = SimpleNamespace(**{f.name: getattr(P, f.name) for f in fields(P)})
    for name, c in constants.items():
        setattr(view, name, c)
    return view


TAU_FLOOR = 1e-12      # times s0: |tau| = sqrt(tau . tau + (TAU_FLOOR s0)^2), smooth at tau = 0


def coupling_pattern(V, mesh, components, couplings):
    """A bilinear form on V that is nonzero exactly where a Jacobian with these couplings can
    be: for each cell, every dof of component i against every dof of the components
    couplings.get(i, all) in the cell (products of the basis functions, positive at the Gauss
    points inside the cell).  A facet term adds nothing to it while its test functions are
    continuous: on a facet they are those of the facet's nodes, which both cells hold."""
    tests, trials = ufl.split(ufl.TestFunction(V)), ufl.split(ufl.TrialFunction(V))

    def total(f):
        return sum(f[k] for k in range(f.ufl_shape[0])) if f.ufl_shape else f

    pattern = sum(total(tests[i]) * total(trials[j])
                  for i, row in enumerate(components)
                  for j, col in enumerate(components) if col in couplings.get(row, components))
    return pattern * compat.gauss_measure(mesh, 2)


# the components each equation of the elastic layer depends on, where it is not all of them:
# equilibrium, div G (grad w - gamma_pl) = 0, sees w and gamma only (not chi or a)
COUPLINGS = {"w": ("w", "gamma")}


class ElasticForms:
    """The fields and UFL forms of one implicit step (u - base)/h = f(u) of the elastic layer
    (antiplane shear, docs/layer.md "Elastic layers"): on the 2-D layer [0, W] x [-L, L] the
    out-of-plane displacement w, the plastic shear strain vector gamma_pl, chi and (when it
    evolves) a, with the stress vector tau = G (grad w - gamma_pl).

    Unknowns (one mixed space V, fem_gouge.compat.mixed_space)
        w      P1             quasi-static equilibrium div tau = 0 (algebraic rows); on y = +-L
                              the driven rows dw/dt = gdot y, i.e. w = +-(L s_init/G + V t),
                              V = gdot L; x = 0, W traction-free (natural)
        gamma  DG0 2-vector   d gamma/dt = gdot_pl(|tau|, chi, a) tau / |tau| (vertex rule)
        chi    P1             eq:chidot2 with s -> |tau| (its plastic work s gdot_pl is
                              tau . d gamma/dt = |tau| gdot_pl)
        a      P1             eq:adot3 with s -> |tau| (only when evolving; otherwise a0)

    Residuals (dx_v the vertex rule, dx_e, dx_d fixed Gauss rules):

        R_w[v]     = int tau . grad v dx_e - int w_extra v dx_e              (interior rows)
        R_g[v]     = int [(gamma - gamma_n)/dt - gdot_pl tau/|tau|] . v dx_v
        R_chi[v]   = as BandForms with s -> |tau|, plus its diffusion integral and, on the
                     interior facets, its jump term (gdot_pl of the DG0 tau jumps: docs/layer.md)
        R_a[v]     = as BandForms with s -> |tau|

    With P1 w on triangles grad w is constant per cell, so tau is a cell constant (on
    quadrilaterals it is for an x-invariant w), and equilibrium of an x-invariant state makes
    tau_y the same in every cell: every node then sees one stress s, the chi and a rows are the
    1-D band's, and the mean of the gamma rows is its <gdot_pl> (docs/layer.md).  |tau| has the
    floor TAU_FLOOR s0 inside the square root so that the Jacobian is finite at tau = 0 (below
    yield gdot_pl = 0, so the flow direction is never needed there).

    gdot     imposed strain rate V/L (1/s); 0 holds the boundary values of w (manufactured
             solutions)
    L        the half-width: y in [-L, L] (the driven rows are the w nodes at |y| = L)
    w_extra, chi_extra   UFL sources added to the w and chi equations (manufactured solutions)
    ends     'free' (x = 0, W traction-free) or 'periodic' (the mesh's nodes on x = W tied to
             those on x = 0: pairs, fem_gouge.periodic; the chi diffusion's facet term is not
             assembled across that seam, docs/layer.md)

    Attributes used by the solver and the problem: V, u, u_n, dt, components, evolve_a,
    evolve_s (False) and s = s_n = None (no global unknown), scales, row_layout(), F, J,
    jacobian_pattern (COUPLINGS: the equilibrium rows see only w and gamma); for the outputs tau,
    tau_norm, gdot_pl (UFL at the new state), chi, a, dx_v, volume.
    """

    def __init__(self, P: Params, mesh, gdot: float, L: float, *, evolve_a: bool | None = None,
                 w_extra=None, chi_extra=None, diffusion_degree: int = DIFFUSION_DEGREE,
                 ends: str = "free"):
        if compat.gdim(mesh) != 2:
            raise ParameterError("kind 'elastic-layer' needs a 2-D mesh")
        if P.closure != "quasi-stationary":
            raise ParameterError(f"closure = {P.closure!r}: kind 'elastic-layer' has only the "
                                 "quasi-stationary closure")
        if diffusion_degree < 1:
            raise ParameterError(f"diffusion_degree = {diffusion_degree}: must be >= 1")
        if ends not in ("free", "periodic"):
            raise ParameterError(f"ends = {ends!r}: expected 'free' or 'periodic'")
        self.P, self.mesh, self.gdot, self.L = P, mesh, float(gdot), float(L)
        self.comm = compat.mesh_comm(mesh)
        self.evolve_a = (P.kappa0 > 0) if evolve_a is None else bool(evolve_a)
        self.evolve_s = False
        self.s = self.s_n = None               # no global stress unknown
        self.scales = Scales.of(P)
        self.components = ("w", "gamma", "chi", "a") if self.evolve_a else ("w", "gamma", "chi")
        parts = [("CG", 1, 1), ("DG", 0, 2), ("CG", 1, 1)] + [("CG", 1, 1)] * self.evolve_a
        self.V = compat.mixed_space(mesh, parts)
        self.u = compat.function(self.V, "u")
        self.u_n = compat.function(self.V, "u_n")
        self.dt = compat.constant(mesh, 1.0)

        parts_u, parts_n = ufl.split(self.u), ufl.split(self.u_n)
        tests = ufl.TestFunctions(self.V)
        w, gam, chi = parts_u[:3]
        gam_n, chi_n = parts_n[1], parts_n[2]
        v_w, v_g, v_chi = tests[:3]
        if self.evolve_a:
            a, a_n, v_a = parts_u[3], parts_n[3], tests[3]
        else:
            a = a_n = compat.constant(mesh, P.a0)
        self.w, self.gamma, self.chi, self.a, self.chi_n, self.a_n = w, gam, chi, a, chi_n, a_n
        self.dx_v = compat.vertex_measure(mesh)
        self.dx_e = compat.gauss_measure(mesh, 2)
        self.dx_d = compat.gauss_measure(mesh, diffusion_degree)
        dt = self.dt

        tau = self.tau = P.G * (ufl.grad(w) - gam)
        tn = self.tau_norm = ufl.sqrt(ufl.dot(tau, tau) + (TAU_FLOOR * P.s0) ** 2)
        g = self.gdot_pl = laws.gdot_pl(P, tn, chi, a)
        lumped = ufl.dot((gam - gam_n) / dt - g / tn * tau, v_g) \
            + ((chi - chi_n) / dt - laws.chi_source(P, tn, chi, a)) * v_chi
        if chi_extra is not None:
            lumped = lumped - chi_extra * v_chi
        if self.evolve_a:
            lumped = lumped + ((a - a_n) / dt - laws.a_rate(P, tn, chi, a)) * v_a
        elastic = ufl.dot(tau, ufl.grad(v_w))
        if w_extra is not None:
            elastic = elastic - w_extra * v_w
        F = lumped * self.dx_v + elastic * self.dx_e
        if P.D0 > 0:
            # -(gdot_pl v / a^3) div(flux) integrated by parts cell by cell: gdot_pl of the
            # DG0 stress jumps between cells, so the facets keep the jump of gdot_pl v / a^3
            # against the mean flux (without it the term is inconsistent where tau varies);
            # v and a are continuous, so that jump is (gdot_pl+ - gdot_pl-) v / a^3 n+, written
            # so (with v+ alone the facet kernel has half the rows; 22 % cheaper, same Jacobian
            # to 3e-16)
            a3 = a * a * a
            flux = laws.diffusivity_chi(P, a) * ufl.grad(a3 * chi)
            weight = g * v_chi / a3
            n = ufl.FacetNormal(mesh)
            F = F + ufl.dot(flux, ufl.grad(weight)) * self.dx_d \
                - (g("+") - g("-")) * (v_chi / a3)("+") * ufl.dot(ufl.avg(flux), n("+")) \
                * compat.gauss_measure(mesh, diffusion_degree, "dS")
        self.F = F
        self.J = ufl.derivative(F, self.u, ufl.TrialFunction(self.V))
        self.jacobian_pattern = coupling_pattern(self.V, mesh, self.components, COUPLINGS)

        # each component's space and the dof of V of each of its local dofs (compat.sub_space_dofs)
        self.n_owned = compat.owned_nodes(self.V) * compat.block_size(self.V)
        self.sub = {name: compat.sub_space_dofs(self.V, i)
                    for i, name in enumerate(self.components)}
        self.Q = self.sub["chi"][0]                      # the scalar P1 space of chi
        mass = compat.form(sum(tests[i] for i in (0, 2, 3)[:len(self.components) - 1])
                           * self.dx_v + (v_g[0] + v_g[1]) * self.dx_v)
        b = compat.create_vector(mass)
        compat.assemble_vector_into(b, mass)
        self.lumped_mass = b.array_r[:self.n_owned].copy()
        chi_owned = self.owned("chi")
        self.volume = self.comm.allreduce(float(self.lumped_mass[chi_owned].sum()), op=MPI.SUM)
        self.pairs = None
        if ends == "periodic":       # the P1 components' pairs (gamma, DG0, has none)
            self.pairs = periodic.dof_pairs(self, [c for c in self.components if c != "gamma"])

    def owned(self, name: str) -> np.ndarray:
        """The owned dofs of V of component `name`, in the order of the owned dofs of its
        own space (blocked per cell for gamma)."""
        Vi, d = self.sub[name]
        n = compat.owned_nodes(Vi) * compat.block_size(Vi)
        if np.any(d[:n] >= self.n_owned) or np.any(d[n:] < self.n_owned):
            raise RuntimeError(f"the owned dofs of {name} are not owned dofs of V")
        return d[:n]

    def row_layout(self) -> RowLayout:
        """Scales: w by L s0/G (the displacement at the yield strain), gamma by s0/G, chi and a
        as the band; rows weighted by their lumped mass (the w rows by G times it: only a row
        scaling of the equilibrium); chi and a positive; the interior w rows algebraic, those at |y| = L
        driven at the rate gdot y; w the elliptic block, seeing the rest through gamma
        (blocked per cell)."""
        P, sc = self.P, self.scales
        scale = np.empty(self.n_owned)
        weight = self.lumped_mass.copy()
        w_dofs, g_dofs = self.owned("w"), self.owned("gamma")
        scale[w_dofs] = self.L * P.s0 / P.G
        weight[w_dofs] *= P.G
        scale[g_dofs] = P.s0 / P.G
        positive = [self.owned("chi")]
        scale[positive[0]] = sc.chi
        if self.evolve_a:
            positive.append(self.owned("a"))
            scale[positive[1]] = sc.a
        y = compat.dof_coordinates(self.sub["w"][0])[:len(w_dofs), 1]
        edge = np.abs(np.abs(y) - self.L) <= 1e-9 * self.L
        return RowLayout(scale=scale, weight=weight, positive=np.sort(np.concatenate(positive)),
                         algebraic=w_dofs[~edge], driven=w_dofs[edge],
                         driven_rate=self.gdot * y[edge], elliptic=w_dofs,
                         flux_blocks=g_dofs.reshape(-1, 2), periodic=self.pairs)
