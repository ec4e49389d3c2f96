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

import ufl
from mpi4py import MPI

from . import compat, laws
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
    allreduced).
    """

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
