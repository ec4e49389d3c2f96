"""The STZ constitutive laws with grain fragmentation, each written once.

Every law takes plain numbers, NumPy arrays (real or complex, for complex-step derivatives) or
UFL expressions; the backend is chosen from the arguments, so the 0-D solver, the finite-volume
reference and the finite-element forms evaluate the same lines.  Equation labels are the paper's.
"""
from __future__ import annotations

import numpy as np

from .params import Params


class _NumpyOps:
    exp, sqrt, tanh, log, cosh, sinh = np.exp, np.sqrt, np.tanh, np.log, np.cosh, np.sinh

    @staticmethod
    def where(cond, a, b):
        return np.where(cond, a, b)

    @staticmethod
    def gt(x, y):
        return np.real(x) > np.real(y)


class _UflOps:
    def __init__(self):
        import ufl
        self.ufl = ufl
        self.exp, self.sqrt, self.tanh, self.log = ufl.exp, ufl.sqrt, ufl.tanh, ufl.ln
        self.cosh, self.sinh = ufl.cosh, ufl.sinh

    def where(self, cond, a, b):
        return self.ufl.conditional(cond, a, b)

    def gt(self, x, y):
        return self.ufl.gt(x, y)


_NUMPY = _NumpyOps()
_UFL = None


def ops(*args):
    """The math backend for these arguments: UFL if any of them is a UFL expression."""
    global _UFL
    for x in args:
        if type(x).__module__.startswith("ufl") or hasattr(x, "ufl_shape"):
            if _UFL is None:
                _UFL = _UflOps()
            return _UFL
    return _NUMPY


# --- grain scale ---------------------------------------------------------------------------
def tau(P: Params, a):
    """Inertial time tau = a sqrt(rho_G / p) (remark after eq:strainrate)."""
    return a * np.sqrt(P.rho_G / P.p)


def p_th(P: Params, a):
    """Threshold pressure p_th = sqrt(2 E gamma_G / (pi a)) (Sec. V)."""
    return ops(a).sqrt(2.0 * P.E * P.gamma_G / (np.pi * a))


def kappa(P: Params, a):
    """Breakage factor kappa = kappa0 exp(-p_th(a)/p) (Sec. V, eq:adot1)."""
    return P.kappa0 * ops(a).exp(-p_th(P, a) / P.p)


def kappa_chi(P: Params, a):
    """Breakage factor of the chi source: exp(-p_th/p) (eq:chidot) or, with
    breakage_exponent='printed', exp(-gamma_G/(p a)) as printed in eq:chidot2."""
    if P.breakage_exponent == "printed":
        return P.kappa0 * ops(a).exp(-P.gamma_G / (P.p * a))
    return kappa(P, a)


# --- STZ closure -----------------------------------------------------------------------------
# stz: the transient closure's unknowns (Lambda, mu) at the same points, mu = atanh(m) = -psi'(m)
# (eq:dpsidm), or None for the quasi-stationary closure (Lambda = 2 exp(-1/chi), m = m_eq(s)).
# mu rather than m: below yield m -> T = 1 and the factors T - m, (T - m)/(1 - m^2) of eq:m and
# eq:Lambda_eq are then exponentially small in mu but not representable in m (1 - m < 1e-16).
def Lambda(P: Params, chi):
    """Quasi-stationary STZ density Lambda = 2 exp(-1/chi) (eq:Lambda_eq, the paper's
    approximation)."""
    return 2.0 * ops(chi).exp(-1.0 / chi)


def _Lambda_of(P: Params, chi, stz):
    return Lambda(P, chi) if stz is None else stz[0]


def C(P: Params, s):
    """Rate factor C(s) = R0 (Sec. VIII)."""
    return P.R0


def _T_argument(P: Params, s, chi, a, stz=None):
    """A eps0 s/(p eps_Z chi), the argument of the tanh T (A below eq:W2)."""
    A = 1.0 - kappa(P, a) * (1.0 - 3.0 * P.p * a / P.gamma_G * P.eps_Z * (chi + 1.0)
                             * _Lambda_of(P, chi, stz))
    return A * P.eps0 * s / (P.p * P.eps_Z * chi)


def T(P: Params, s, chi, a, stz=None):
    """T(s) = tanh(A eps0 s/(p eps_Z chi)) with A below eq:W2, or 1 (T_law='unity', the paper's)."""
    if P.T_law == "unity":
        return 1.0
    return ops(s, chi, a).tanh(_T_argument(P, s, chi, a, stz))


def T_minus_m_eq(P: Params, s, chi, a):
    """The driving factor T(s) - m_eq(s) of eq:D_pl, with m_eq the stable root of eq:m_eq.

    rho = 0: m_eq = T below the yield stress (s T < s0) and s0/s above it.
    rho > 0: m_eq = 2 T / (B + sqrt(B^2 - 4 s T / s0)), B = 1 + s T / s0 + rho / (2 C),
    the smaller root of eq:m_eq written without cancellation.
    """
    o = ops(s, chi, a)
    Ts = T(P, s, chi, a)
    if P.rho == 0.0:
        above = o.gt(s * Ts, P.s0)
        s_safe = o.where(above, s, P.s0)          # no division by a small or negative s
        return o.where(above, Ts - P.s0 / s_safe, 0.0 * s)
    B = 1.0 + s * Ts / P.s0 + P.rho / (2.0 * C(P, s))
    m_eq = 2.0 * Ts / (B + o.sqrt(B * B - 4.0 * s * Ts / P.s0))
    return Ts - m_eq


def _tanh_mu(o, mu):
    """m = tanh(mu) as (1 - exp(-2|mu|))/(1 + exp(-2|mu|)) with mu's sign: UFL differentiates
    tanh through cosh(2 mu), which overflows (NaN) above mu ~ 355, where m = 1 to round-off."""
    pos = o.gt(mu, 0.0)
    e = o.exp(-2.0 * o.where(pos, mu, -mu))
    return o.where(pos, 1.0, -1.0) * (1.0 - e) / (1.0 + e)


def T_minus_m(P: Params, s, chi, a, stz):
    """(T - m, (T - m) cosh mu, (T - m) cosh^2 mu), m = tanh mu, without cancellation: for T = 1
    (2/(1 + exp(2 mu)), exp(-mu), (1 + exp(-2 mu))/2); for T = tanh x, sinh(x - mu)/(cosh x
    cosh mu) times 1, cosh mu, cosh^2 mu."""
    mu = stz[1]
    o = ops(s, chi, a, mu)
    if P.T_law == "unity":
        pos = o.gt(mu, 0.0)
        e = o.exp(-2.0 * o.where(pos, mu, 0.0 * mu))        # exp(-2 mu) for mu > 0, else 1
        f = o.exp(2.0 * o.where(pos, 0.0 * mu, mu))         # exp(2 mu) for mu <= 0, else 1
        D = o.where(pos, 2.0 * e / (1.0 + e), 2.0 / (1.0 + f))
        return D, o.exp(-mu), 0.5 * (1.0 + o.exp(-2.0 * mu))
    x = _T_argument(P, s, chi, a, stz)
    Dc = o.sinh(x - mu) / o.cosh(x)
    return Dc / o.cosh(mu), Dc, Dc * o.cosh(mu)


def Lambda_eq(P: Params, chi, mu):
    """Steady STZ density of eq:Lambda_eq: 'exact' exp(-1/chi + psi(m) - m psi'(m))
    = 2 exp(-1/chi) cosh(mu) (eq:psi, eq:dpsidm: psi - m psi' = ln 2 - ln(1 - m^2)/2), or the
    paper's 'approximate' 2 exp(-1/chi) (the value at m = 0) (option Lambda_eq_law)."""
    if P.Lambda_eq_law == "approximate":
        return Lambda(P, chi)
    return Lambda(P, chi) * ops(chi, mu).cosh(mu)


def gdot_pl(P: Params, s, chi, a, stz=None):
    """Plastic strain rate gdot_pl = 2 eps0 Lambda C (T - m) / tau(a) (eq:D_pl); quasi-stationary
    (stz None): Lambda = 2 exp(-1/chi), m = m_eq (eq:q_s)."""
    if stz is None:
        return 2.0 * P.eps0 * Lambda(P, chi) * C(P, s) * T_minus_m_eq(P, s, chi, a) / tau(P, a)
    return 2.0 * P.eps0 * stz[0] * C(P, s) * T_minus_m(P, s, chi, a, stz)[0] / tau(P, a)


def Lambda_rate(P: Params, s, chi, a, stz):
    """dLambda/dt of eq:Lambda: [Gamma_tilde (Lambda_eq - Lambda) + 3 tau (da/dt / a) Lambda]/tau,
    Gamma_tilde = rho + Gamma, Gamma = (2 s/s0) C (T - m) (eq:Gamma: the mechanical work per STZ
    present, tau gdot_pl s/(eps0 s0 Lambda)), tau of the first term times stz_time_factor.
    (T - m) Lambda_eq is formed as (T - m) cosh mu times 2 exp(-1/chi) for the exact
    eq:Lambda_eq (cosh mu alone may overflow)."""
    Lam, mu = stz
    D, Dc, _ = T_minus_m(P, s, chi, a, stz)
    work = 2.0 * s / P.s0 * C(P, s)
    Lam_a = Lambda(P, chi)
    D_eq = Lam_a * (D if P.Lambda_eq_law == "approximate" else Dc)     # (T - m) Lambda_eq
    relax = work * (D_eq - D * Lam)
    if P.rho > 0.0:
        relax = relax + P.rho * (Lambda_eq(P, chi, mu) - Lam)
    return relax / (P.stz_time_factor * tau(P, a)) + 3.0 * a_rate(P, s, chi, a, stz) / a * Lam


def mu_rate(P: Params, s, chi, a, stz):
    """dmu/dt = cosh^2(mu) dm/dt, with eq:m's tau (dLambda/dt)/Lambda replaced by eq:Lambda (the
    3 tau adot/a terms cancel: m = (N+ - N-)/(N+ + N-) does not depend on the number of grains):
    tau dm/dt = 2 C (T - m) - Gamma_tilde m Lambda_eq/Lambda, tau times stz_time_factor."""
    Lam, mu = stz
    o = ops(s, chi, a, mu)
    _, _, Dc2 = T_minus_m(P, s, chi, a, stz)
    noise = 2.0 * s / P.s0 * C(P, s) * Dc2                  # Gamma cosh^2 mu
    if P.rho > 0.0:
        noise = noise + P.rho * o.cosh(mu) ** 2
    loss = noise * _tanh_mu(o, mu) * Lambda_eq(P, chi, mu) / Lam
    return (2.0 * C(P, s) * Dc2 - loss) / (P.stz_time_factor * tau(P, a))


MU_UNITY = 0.5 * float(np.log(2.0 / np.finfo(float).eps))   # T = 1: T - m = 2/(1 + e^{2 mu}) = eps


def stz_initial(P: Params, s, chi, a):
    """The transient closure's initial (Lambda, mu): the quasi-stationary state at the initial
    stress s below yield, Lambda = 2 exp(-1/chi) and m = m_eq(s) = T(s), i.e. mu = the tanh
    argument of T, or for T = 1 (m = 1, mu infinite) MU_UNITY, where T - m is round-off."""
    mu = MU_UNITY + 0.0 * chi if P.T_law == "unity" else _T_argument(P, s, chi, a) + 0.0 * chi
    return Lambda(P, chi), mu


def chi_hat(P: Params, q):
    """Steady-state compactivity chi_hat(q): chi_hat0, or eq:vft inverted for chi_hat.

    The VFT inversion solves ln(q0/q) = A/x + alpha_eff(x) for x > chi_hat0 by a fixed number of
    Newton steps on u = ln(x - chi_hat0), so that the same lines build a UFL expression.
    """
    if P.chi_hat_law == "constant":
        return P.chi_hat0
    o = ops(q)
    c0, c1 = P.chi_hat0, P.vft_chi_hat1
    lhs = o.log(P.vft_q0 / o.where(o.gt(q, 1e-300 * P.vft_q0), q, 1e-300 * P.vft_q0))
    u = np.log(P.vft_chi_hatA - c0) + 0.0 * q
    for _ in range(VFT_NEWTON_STEPS):
        d = o.exp(u)
        x = c0 + d
        decay = o.exp(-P.vft_b * d / (P.vft_chi_hatA - c0))
        f = P.vft_A / x + c1 / d * decay - lhs
        dfdu = d * (-P.vft_A / x**2 - c1 / d**2 * decay
                    - c1 / d * decay * P.vft_b / (P.vft_chi_hatA - c0))
        u = u - f / dfdu
    return c0 + o.exp(u)


VFT_NEWTON_STEPS = 30


# --- evolution laws --------------------------------------------------------------------------
def chi_source(P: Params, s, chi, a, stz=None):
    """Local part of eq:chidot2: (1 - chi/chi_hat(q)) (s/p) gdot_pl (1 - kappa)/(c0 eps_Z)."""
    g = gdot_pl(P, s, chi, a, stz)
    ch = chi_hat(P, tau(P, a) * g)
    return (1.0 - chi / ch) * (s / P.p) * g * (1.0 - kappa_chi(P, a)) / (P.c0 * P.eps_Z)


def a_rate(P: Params, s, chi, a, stz=None):
    """Grain size rate da/dt = -kappa(a) gdot_pl s a^2 / gamma_G (eq:adot3)."""
    return -kappa(P, a) * gdot_pl(P, s, chi, a, stz) * s * a * a / P.gamma_G


def s_rate(P: Params, gdot, mean_gdot_pl):
    """Stress rate ds/dt = G (gdot - <gdot_pl>) (eq:sdot, eq:sdot2)."""
    return P.G * (gdot - mean_gdot_pl)


def diffusivity_chi(P: Params, a):
    """Grain-scale diffusivity D0 a^2 of eq:Xdot3."""
    return P.D0 * a * a


# --- energy budget per unit volume (Sec. VIII) -----------------------------------------------
def plastic_work_rate(P: Params, s, gdot_pl):
    """Plastic work rate s gdot_pl (Sec. VIII)."""
    return s * gdot_pl


def fracture_rate(P: Params, a, adot):
    """New-surface energy rate dU_G/dt / V0 = -(gamma_G / a^2) da/dt (eq:U_G)."""
    return -P.gamma_G / (a * a) * adot


def Lambda_qs_rate(P: Params, chi, chidot):
    """dLambda/dt of the quasi-stationary Lambda = 2 exp(-1/chi) (eq:Lambda_eq):
    (2/chi^2) exp(-1/chi) dchi/dt."""
    return 2.0 / (chi * chi) * ops(chi).exp(-1.0 / chi) * chidot


def compaction_rate(P: Params, chi, a, chidot, adot, Lambdadot):
    """Work against the pressure p dV/dt / V0 = p eps_Z [c0 (chidot + 3 chi adot/a) + Lambdadot]
    (eq:V with C_eff = c0 V0/a^3, X = eps_Z a^3 chi; Sec. VIII).  Lambdadot: dLambda/dt: the
    transient closure's unknown's, or Lambda_qs_rate (the paper's 2/chi^2 exp(-1/chi) chidot)."""
    return P.p * P.eps_Z * (P.c0 * (chidot + 3.0 * chi * adot / a) + Lambdadot)


def heat_rate(P: Params, s, chi, a, gdot_pl, adot):
    """Heat flux to the reservoir per unit volume, Q/V0 = K p X / V0 (eq:Q with theta = 0), with
    the transport coefficient K that the chi equation implies (eq:Xdot2 at chi = chi_hat(q),
    the breakage factor of its chi source):
        Q/V0 = (chi/chi_hat(q)) s gdot_pl (1 - kappa_chi) - 3 p eps_Z c0 chi adot/a.
    adot: da/dt as the compaction rate gets it."""
    ch = chi_hat(P, tau(P, a) * gdot_pl)
    return (chi / ch * s * gdot_pl * (1.0 - kappa_chi(P, a))
            - 3.0 * P.p * P.eps_Z * P.c0 * chi * adot / a)


def steady_flow_stress_no_breakage(P: Params, gdot: float) -> float:
    """Closed-form steady flow stress without breakage, chi = chi_hat0, T = 1, rho = 0:
    s = s0 / (1 - gdot tau(a0) / (4 eps0 R0 exp(-1/chi_hat0)))  (from eq:q_s)."""
    x = gdot * tau(P, P.a0) / (4.0 * P.eps0 * P.R0 * np.exp(-1.0 / P.chi_hat0))
    if x >= 1.0:
        raise ValueError("no steady state: gdot exceeds the maximal plastic rate at chi_hat0")
    return P.s0 / (1.0 - x)
