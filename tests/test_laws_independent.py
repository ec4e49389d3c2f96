"""Every law of fem_gouge/laws.py against its equation written out here, independently.

The physics tests elsewhere compare code paths that call the same law functions, so they agree
with each other whatever a law says (issue 15, item 6).  Here each law is evaluated at a few
states -- below and above the yield stress, large and small grains, breakage on and off, every
model option -- and compared at rtol 1e-12 with the paper's formula (Lieou, Elbanna & Carlson;
equation labels are the paper's \\labels, see /work/shared/MODEL.md) written in plain `math`.
Nothing of fem_gouge is used but the constants of fem_gouge.params.Params; in particular no
helper of laws.py is reused (the expected values are built from the constants alone, e.g. the
grain-scale factors are rewritten inside every formula that needs them).
"""
import math

import pytest

from fem_gouge import laws
from fem_gouge.params import Params

RTOL = 1e-12
# below yield the VFT inversion in laws.chi_hat sees q = 0 and divides by an underflowed 0 on
# its way to a chi_hat that the factor gdot_pl = 0 then cancels
pytestmark = pytest.mark.filterwarnings("ignore:divide by zero encountered:RuntimeWarning")

BASE = Params()
NO_BREAKAGE = Params(kappa0=0.0)
TANH = Params(T_law="tanh")
NOISE = Params(T_law="tanh", rho=0.02)          # rho/(2 R0) = 1: the thermal term matters
PRINTED = Params(breakage_exponent="printed")
VFT = Params(chi_hat_law="vft", vft_q0=1e-2, vft_A=0.5, vft_chi_hat1=0.05, vft_b=2.0,
             vft_chi_hatA=0.2)
# a second set of constants, every one different from the paper's, so that a law that mixes up
# two constants of equal default value (or hard-codes one) cannot pass
ODD = Params(p=40e6, s0=12e6, E=50e9, G=80e6, gamma_G=2.5, rho_G=2600.0, kappa0=0.3, R0=0.03,
             c0=0.02, chi_hat0=0.14, eps0=1.2, eps_Z=0.4, D0=3.0, a0=2e-4)
PARAMS = {"paper": BASE, "no-breakage": NO_BREAKAGE, "tanh": TANH, "noise": NOISE,
          "printed": PRINTED, "vft": VFT, "odd": ODD}

# (s [Pa], chi, a [m]): below yield (s < s0), above it with large and small grains; at the
# low stress the argument of the tanh T is O(1), so that T depends on its factor A there
STATES = {
    "low-stress": (1.5e6, 0.1, 1e-4),
    "below-yield": (10e6, 0.06, 1e-4),
    "above-yield-large-a": (20e6, 0.09, 1e-4),
    "above-yield-small-a": (17e6, 0.11, 3e-6),
    "far-above-yield": (30e6, 0.07, 2e-5),
}
A_VALUES = (1e-4, 2e-5, 3e-6, 1e-6)


def close(got, want):
    """Relative agreement at RTOL, exact for an expected 0."""
    got = float(got)
    if want == 0.0:
        return got == 0.0
    return math.isclose(got, want, rel_tol=RTOL, abs_tol=0.0)


def check(got, want, what):
    assert close(got, want), f"{what}: laws gives {float(got)!r}, the paper's formula {want!r}"


# --- the paper's formulas, written out from the constants ---------------------------------------
def ref_tau(P, a):
    # remark after eq:strainrate: tau = a sqrt(rho_G / p)
    return a * math.sqrt(P.rho_G / P.p)


def ref_p_th(P, a):
    # Sec. V: p_th = sqrt(2 E gamma_G / (pi a))
    return math.sqrt(2.0 * P.E * P.gamma_G / (math.pi * a))


def ref_kappa(P, a):
    # Sec. V, eq:adot1: kappa0 exp(-p_th / p)
    return P.kappa0 * math.exp(-math.sqrt(2.0 * P.E * P.gamma_G / (math.pi * a)) / P.p)


def ref_kappa_chi(P, a):
    # eq:chidot: kappa0 exp(-p_th/p); eq:chidot2 as printed: kappa0 exp(-gamma_G / (p a))
    if P.breakage_exponent == "printed":
        return P.kappa0 * math.exp(-P.gamma_G / (P.p * a))
    return ref_kappa(P, a)


def ref_Lambda(chi):
    # eq:Lambda_eq: Lambda_eq ~= 2 exp(-eps_Z a^3 / X) with chi = X / (eps_Z a^3)
    return 2.0 * math.exp(-1.0 / chi)


def ref_T(P, s, chi, a):
    """eq:Ts and the line after it: T = tanh(A eps0 a^3 s / (p X)), X = eps_Z a^3 chi, with
    A = 1 - kappa0 exp(-p_th/p) [1 - (3 p a / gamma_G) eps_Z (X/(eps_Z a^3) + 1) Lambda]
    (below eq:W2); T_law 'unity': T = 1, the paper's choice (Sec. VI)."""
    if P.T_law == "unity":
        return 1.0
    X = P.eps_Z * a ** 3 * chi
    Lam = 2.0 * math.exp(-P.eps_Z * a ** 3 / X)
    p_th = math.sqrt(2.0 * P.E * P.gamma_G / (math.pi * a))
    A = 1.0 - P.kappa0 * math.exp(-p_th / P.p) * (
        1.0 - 3.0 * P.p * a / P.gamma_G * P.eps_Z * (X / (P.eps_Z * a ** 3) + 1.0) * Lam)
    return math.tanh(A * P.eps0 * a ** 3 * s / (P.p * X))


def ref_m_eq(P, s, chi, a):
    """eq:m_eq exactly as printed (the smaller root, s0/(2s) [B - sqrt(B^2 - 4 s T/s0)]); for
    rho = 0 the exchange-of-stability form printed after it."""
    T = ref_T(P, s, chi, a)
    C = P.R0                                         # Sec. VIII: C(s) = R0
    if P.rho == 0.0:
        return T if (s / P.s0) * T < 1.0 else P.s0 / s
    B = 1.0 + s / P.s0 * T + P.rho / (2.0 * C)
    return P.s0 / (2.0 * s) * B - P.s0 / (2.0 * s) * math.sqrt(B ** 2 - 4.0 * s / P.s0 * T)


def ref_gdot_pl(P, s, chi, a):
    """eq:D_pl with Lambda = Lambda_eq and m = m_eq: tau gdot_pl = 2 eps0 Lambda C (T - m)."""
    tau = a * math.sqrt(P.rho_G / P.p)
    T = ref_T(P, s, chi, a)
    return 2.0 * P.eps0 * 2.0 * math.exp(-1.0 / chi) * P.R0 * (T - ref_m_eq(P, s, chi, a)) / tau


def ref_gdot_pl_q_s(P, s, chi, a):
    """eq:q_s, the default model (T = 1, rho = 0): q = tau gdot_pl = 4 eps0 e^(-1/chi) R0
    (1 - m_eq), m_eq = 1 below yield (s < s0) and s0/s above."""
    m_eq = 1.0 if s < P.s0 else P.s0 / s
    return 4.0 * P.eps0 * math.exp(-1.0 / chi) * P.R0 * (1.0 - m_eq) / (a * math.sqrt(P.rho_G / P.p))


def vft_rhs(P, x):
    """eq:vft: ln(q0/q) = A/x + alpha_eff(x), alpha_eff = chi1/(x - chi0) exp(-b (x - chi0) /
    (chiA - chi0))."""
    d = x - P.chi_hat0
    return P.vft_A / x + P.vft_chi_hat1 / d * math.exp(-P.vft_b * d / (P.vft_chi_hatA - P.chi_hat0))


def ref_chi_hat(P, q):
    """chi_hat0, or eq:vft solved for chi_hat > chi_hat0 by bisection (the right side of eq:vft
    falls monotonically from +inf at chi_hat0 to 0)."""
    if P.chi_hat_law == "constant":
        return P.chi_hat0
    target = math.log(P.vft_q0 / q)
    lo, hi = P.chi_hat0, P.chi_hat0 + 1.0
    while vft_rhs(P, hi) > target:
        hi = P.chi_hat0 + 2.0 * (hi - P.chi_hat0)
    for _ in range(400):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if vft_rhs(P, mid) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def ref_chi_source(P, s, chi, a):
    """Local part of eq:chidot2 (eq:chidot for the p_th exponent):
    (1 - chi/chi_hat(q)) (s/p) gdot_pl (1 - kappa0 e^{...}) / (c0 eps_Z), q = tau gdot_pl."""
    g = ref_gdot_pl(P, s, chi, a)
    q = a * math.sqrt(P.rho_G / P.p) * g
    ch = ref_chi_hat(P, q) if g > 0 else P.chi_hat0     # the factor g = 0 makes it irrelevant
    return (1.0 - chi / ch) * (s / P.p) * g * (1.0 - ref_kappa_chi(P, a)) / (P.c0 * P.eps_Z)


def ref_a_rate(P, s, chi, a):
    # eq:adot3 (= eq:adot1): da/dt = -kappa0 exp(-p_th/p) gdot_pl s a^2 / gamma_G
    p_th = math.sqrt(2.0 * P.E * P.gamma_G / (math.pi * a))
    return -P.kappa0 * math.exp(-p_th / P.p) * ref_gdot_pl(P, s, chi, a) * s / P.gamma_G * a ** 2


# --- the grain scale ------------------------------------------------------------------------------
@pytest.mark.parametrize("pname", ["paper", "odd", "printed", "no-breakage"])
@pytest.mark.parametrize("a", A_VALUES)
def test_grain_scale(pname, a):
    P = PARAMS[pname]
    check(laws.tau(P, a), ref_tau(P, a), "tau")
    check(laws.p_th(P, a), ref_p_th(P, a), "p_th")
    check(laws.kappa(P, a), ref_kappa(P, a), "kappa")
    check(laws.kappa_chi(P, a), ref_kappa_chi(P, a), "kappa_chi")
    check(laws.diffusivity_chi(P, a), P.D0 * a ** 2, "diffusivity_chi (eq:Xdot3: D0 a^2)")


def test_grain_scale_numbers_quoted_in_the_paper():
    """Sec. VIII: tau ~= 8e-7 s; Sec. V: p_th ~= 20 MPa at a = 1e-4 m (quartz)."""
    assert math.isclose(laws.tau(BASE, 1e-4), 8e-7, rel_tol=1e-12)
    assert 20e6 < laws.p_th(BASE, 1e-4) < 22e6


def test_kappa_chi_variants_differ_as_printed():
    """The printed eq:chidot2 exponent gamma_G/(p a) is not p_th/p: at a = 1e-4 m the two
    factors are 0.1 exp(-0.84) and 0.1 exp(-4e-4)."""
    a = 1e-4
    assert close(laws.kappa_chi(PRINTED, a), 0.1 * math.exp(-1.0 / (25e6 * 1e-4)))
    assert close(laws.kappa_chi(BASE, a),
                 0.1 * math.exp(-math.sqrt(2 * 70e9 * 1.0 / (math.pi * 1e-4)) / 25e6))
    assert laws.kappa_chi(PRINTED, a) > 2 * laws.kappa_chi(BASE, a)


# --- the STZ closure ------------------------------------------------------------------------------
@pytest.mark.parametrize("chi", [0.03, 0.055, 0.09, 0.12, 0.3])
def test_Lambda(chi):
    for P in (BASE, ODD):
        check(laws.Lambda(P, chi), ref_Lambda(chi), "Lambda")
    assert laws.C(BASE, 17e6) == BASE.R0 and laws.C(ODD, 1e6) == ODD.R0       # Sec. VIII


@pytest.mark.parametrize("state", list(STATES))
@pytest.mark.parametrize("pname", ["paper", "tanh", "noise", "odd", "no-breakage"])
def test_T_m_eq_and_plastic_rate(pname, state):
    P = PARAMS[pname]
    s, chi, a = STATES[state]
    check(laws.T(P, s, chi, a), ref_T(P, s, chi, a), "T")
    want = ref_T(P, s, chi, a) - ref_m_eq(P, s, chi, a)
    if P.rho == 0.0 and s < P.s0:
        assert want == 0.0                           # jammed below yield
    check(laws.T_minus_m_eq(P, s, chi, a), want, "T - m_eq")
    check(laws.gdot_pl(P, s, chi, a), ref_gdot_pl(P, s, chi, a), "gdot_pl (eq:D_pl)")
    if P.T_law == "unity":
        check(laws.gdot_pl(P, s, chi, a), ref_gdot_pl_q_s(P, s, chi, a), "gdot_pl (eq:q_s)")


def test_tanh_T_is_nearly_one_above_yield_as_the_paper_says():
    """Sec. VI: the argument of T is large at s >= s0, so T ~= 1; and the thermal noise makes
    T - m_eq positive below yield (creep) where rho = 0 gives exactly 0."""
    s, chi, a = 15e6, 0.1, 1e-4
    assert 1.0 - laws.T(TANH, s, chi, a) < 1e-6
    assert laws.T_minus_m_eq(TANH, 10e6, chi, a) == 0.0
    assert laws.T_minus_m_eq(NOISE, 10e6, chi, a) > 0.01


def test_m_eq_exchange_of_stability_at_the_yield_stress():
    """rho = 0: m_eq = T for s T < s0, s0/s at and above; at s = s0 exactly both give T - m_eq = 0
    (T = 1)."""
    chi, a = 0.09, 1e-4
    assert laws.T_minus_m_eq(BASE, BASE.s0, chi, a) == 0.0
    s = 1.0001 * BASE.s0
    check(laws.T_minus_m_eq(BASE, s, chi, a), 1.0 - BASE.s0 / s, "T - m_eq just above yield")


# laws.chi_hat runs a fixed 30 Newton steps from chi_hat_A: for a root within ~1.3e-3 of
# chi_hat0 (q below ~1e-21 with these constants, i.e. gdot_pl below ~1e-15 /s) they have not
# converged and chi_hat is up to 0.8 % low (reported in issue 15; laws.py left as it is)
VFT_UNCONVERGED = pytest.mark.xfail(strict=True, reason="laws.chi_hat: 30 Newton steps do not "
                                    "converge for q < ~1e-21 (root near chi_hat0)")


@pytest.mark.parametrize("x", [pytest.param(0.121, marks=VFT_UNCONVERGED), 0.1215, 0.13, 0.15,
                               0.19, 0.25, 1.0])
def test_chi_hat_vft_inverts_eq_vft(x):
    """laws.chi_hat(q(x)) = x, q(x) from eq:vft written forward: 1/q = exp(A/x + alpha_eff)/q0."""
    q = VFT.vft_q0 * math.exp(-vft_rhs(VFT, x))
    check(laws.chi_hat(VFT, q), x, "chi_hat (eq:vft)")
    check(laws.chi_hat(VFT, q), ref_chi_hat(VFT, q), "chi_hat vs bisection")


def test_chi_hat_constant():
    for q in (0.0, 1e-9, 1e-5, 1.0):
        assert laws.chi_hat(BASE, q) == BASE.chi_hat0
        assert laws.chi_hat(ODD, q) == ODD.chi_hat0


# --- the evolution laws ---------------------------------------------------------------------------
@pytest.mark.parametrize("state", list(STATES))
@pytest.mark.parametrize("pname", list(PARAMS))
def test_chi_source_and_a_rate(pname, state):
    P = PARAMS[pname]
    s, chi, a = STATES[state]
    check(laws.chi_source(P, s, chi, a), ref_chi_source(P, s, chi, a), "chi_source (eq:chidot2)")
    check(laws.a_rate(P, s, chi, a), ref_a_rate(P, s, chi, a), "a_rate (eq:adot3)")
    if P.kappa0 == 0.0 or (P.rho == 0.0 and s < P.s0):
        assert float(laws.a_rate(P, s, chi, a)) == 0.0        # no breakage / no flow


def test_chi_source_vft_uses_chi_hat_of_the_inertial_number():
    """With the VFT law chi_hat depends on q = tau gdot_pl: the source differs from the constant
    law's (chi_hat > chi_hat0) by exactly the factor (1 - chi/chi_hat(q))/(1 - chi/chi_hat0)."""
    s, chi, a = STATES["above-yield-large-a"]
    q = ref_tau(VFT, a) * ref_gdot_pl(VFT, s, chi, a)
    ratio = (1 - chi / ref_chi_hat(VFT, q)) / (1 - chi / VFT.chi_hat0)
    assert ratio > 1.0
    check(laws.chi_source(VFT, s, chi, a) / laws.chi_source(BASE, s, chi, a), ratio,
          "VFT / constant chi source")


@pytest.mark.parametrize("gdot,mean", [(0.1, 0.0), (0.1, 0.04), (10.0, 17.0)])
def test_s_rate(gdot, mean):
    for P in (BASE, ODD):
        # eq:sdot2: ds/dt = G (gdot - (1/2L) int gdot_pl dy), the mean given
        check(laws.s_rate(P, gdot, mean), P.G * (gdot - mean), "s_rate")


# --- the energy budget (Sec. VIII) ----------------------------------------------------------------
def ref_heat(P, s, chi, a, adot):
    """eq:Q with theta = 0: Q = K p X, K from eq:Xdot2 at the steady state chi = chi_hat(q) (the
    paper's formula for K after eq:Xdot2), per unit volume V ~= V0, with X = eps_Z a^3 chi,
    C_eff = c0 V0 / a^3 and the surface term V0 gamma_G adot/(p a^2) as the chi equation has it,
    -V0 kappa gdot_pl s / p with the chi source's kappa (eq:chidot; eq:chidot2 printed)."""
    g = ref_gdot_pl(P, s, chi, a)
    q = a * math.sqrt(P.rho_G / P.p) * g
    ch = ref_chi_hat(P, q) if g > 0 else P.chi_hat0
    V0 = 1.0
    C_eff = P.c0 * V0 / a ** 3
    K = ((V0 * (s / P.p) * g - C_eff * P.eps_Z * a ** 3 * (3.0 * adot / a) * ch
          - V0 * ref_kappa_chi(P, a) * g * s / P.p) / (P.eps_Z * a ** 3 * ch))
    return K * P.p * P.eps_Z * a ** 3 * chi / V0


@pytest.mark.parametrize("state", list(STATES))
@pytest.mark.parametrize("pname", ["paper", "odd", "no-breakage", "printed", "vft"])
def test_energy_rates(pname, state):
    P = PARAMS[pname]
    s, chi, a = STATES[state]
    g = ref_gdot_pl(P, s, chi, a)
    adot = ref_a_rate(P, s, chi, a)
    chidot = ref_chi_source(P, s, chi, a)
    check(laws.plastic_work_rate(P, s, g), s * g, "plastic_work_rate")
    # dU_G/dt / V0 = -(gamma_G / a^2) da/dt, from U_G = gamma_G V0 / a (eq:U_G) ...
    check(laws.fracture_rate(P, a, adot), -(P.gamma_G / a ** 2) * adot, "fracture_rate")
    # ... = kappa0 exp(-p_th/p) gdot_pl s (Sec. VIII), through the law's own a_rate
    p_th = math.sqrt(2.0 * P.E * P.gamma_G / (math.pi * a))
    check(laws.fracture_rate(P, a, laws.a_rate(P, s, chi, a)),
          P.kappa0 * math.exp(-p_th / P.p) * g * s, "fracture_rate = kappa gdot_pl s")
    # p dV/dt / V0 ~= p eps_Z [c0 (dchi/dt + 3 (da/dt / a) chi) + (2/chi^2) e^{-1/chi} dchi/dt]
    Lambdadot = 2.0 / chi ** 2 * math.exp(-1.0 / chi) * chidot
    check(laws.Lambda_qs_rate(P, chi, chidot), Lambdadot, "Lambda_qs_rate")
    want = P.p * P.eps_Z * (P.c0 * (chidot + 3.0 * adot / a * chi) + Lambdadot)
    check(laws.compaction_rate(P, chi, a, chidot, adot, Lambdadot), want, "compaction_rate")
    check(laws.heat_rate(P, s, chi, a, g, adot), ref_heat(P, s, chi, a, adot), "heat_rate")


@pytest.mark.parametrize("state", list(STATES))
@pytest.mark.parametrize("pname", ["paper", "odd", "printed", "vft", "tanh"])
def test_first_law_at_a_point(pname, state):
    """Along the equations of motion (dchi/dt the chi source, da/dt eq:adot3), plastic work
    minus fracture, compaction and heat is -p eps_Z dLambda/dt, the term of p dV/dt that the
    derivation of eq:chidot drops, plus (kappa_chi - kappa) s gdot_pl where the chi source's
    breakage factor is not eq:adot3's (the printed exponent of eq:chidot2)."""
    P = PARAMS[pname]
    s, chi, a = STATES[state]
    g = ref_gdot_pl(P, s, chi, a)
    adot = ref_a_rate(P, s, chi, a)
    chidot = ref_chi_source(P, s, chi, a)
    Lambdadot = 2.0 / chi ** 2 * math.exp(-1.0 / chi) * chidot
    got = (laws.plastic_work_rate(P, s, g) - laws.fracture_rate(P, a, adot)
           - laws.compaction_rate(P, chi, a, chidot, adot, Lambdadot)
           - laws.heat_rate(P, s, chi, a, g, adot))
    want = -P.p * P.eps_Z * Lambdadot + (ref_kappa_chi(P, a) - ref_kappa(P, a)) * s * g
    scale = s * g + P.p * P.eps_Z * abs(Lambdadot)
    assert abs(got - want) <= 1e-12 * scale, (got, want)
    if g > 0:
        assert got != 0.0          # the first law does not close by construction


@pytest.mark.parametrize("chidot,adot", [(1e-3, -1e-6), (-2e-3, 0.0), (0.0, -5e-7), (4e-2, -3e-5)])
def test_compaction_rate_terms(chidot, adot):
    """Each term of the compaction rate on its own, with signs: compaction by comminution
    (adot < 0) is negative work, dilation (chidot > 0) positive."""
    for P, chi, a in ((BASE, 0.08, 1e-4), (ODD, 0.11, 5e-6)):
        Lambdadot = 2.0 / chi ** 2 * math.exp(-1.0 / chi) * chidot
        want = P.p * P.eps_Z * (P.c0 * (chidot + 3.0 * adot / a * chi) + Lambdadot)
        check(laws.compaction_rate(P, chi, a, chidot, adot, Lambdadot), want, "compaction_rate")
    assert laws.compaction_rate(BASE, 0.08, 1e-4, 0.0, -1e-6, 0.0) < 0
    assert laws.compaction_rate(BASE, 0.08, 1e-4, 1e-3, 0.0, 0.0) > 0
    assert laws.compaction_rate(BASE, 0.08, 1e-4, 0.0, 0.0, 1e-6) > 0


@pytest.mark.parametrize("P", [BASE, ODD], ids=["paper", "odd"])
@pytest.mark.parametrize("gdot", [0.1, 10.0, 15.0])
def test_steady_flow_stress_no_breakage(P, gdot):
    """eq:q_s at chi = chi_hat0, m_eq = s0/s, gdot_pl = gdot: gdot tau(a0) = 4 eps0 e^(-1/chi_hat0)
    R0 (1 - s0/s), solved for s; and the plastic rate at that stress is gdot."""
    tau0 = P.a0 * math.sqrt(P.rho_G / P.p)
    q_max = 4.0 * P.eps0 * math.exp(-1.0 / P.chi_hat0) * P.R0
    want = P.s0 / (1.0 - gdot * tau0 / q_max)
    got = laws.steady_flow_stress_no_breakage(P, gdot)
    check(got, want, "steady flow stress")
    assert math.isclose(ref_gdot_pl_q_s(P, got, P.chi_hat0, P.a0), gdot, rel_tol=1e-10)


def test_steady_flow_stress_refuses_an_unreachable_rate():
    tau0 = BASE.a0 * math.sqrt(BASE.rho_G / BASE.p)
    q_max = 4.0 * BASE.eps0 * math.exp(-1.0 / BASE.chi_hat0) * BASE.R0
    with pytest.raises(ValueError):
        laws.steady_flow_stress_no_breakage(BASE, 1.01 * q_max / tau0)
