"""The transient STZ closure (closure = 'transient'): its laws against eq:Lambda, eq:m, eq:Gamma
and eq:Lambda_eq written out here, its options, and the homogeneous problem: the limit of a short
STZ time is the quasi-stationary closure, the energy budget uses the unknown's dLambda/dt, and
with the paper's T = 1, rho = 0 the yield is delayed (docs/model.md)."""
import math

import numpy as np
import pytest

from fem_gouge import energy, laws, load, simulate
from fem_gouge.params import Params, ParameterError

# a state in flow with every term of eq:Lambda and eq:m non-zero: tanh T, rho > 0, breakage
STATE = dict(s=20e6, chi=0.08, a=5e-5, Lam=1e-5, m=0.7)


def _psi(m):
    """eq:psi."""
    return math.log(2) - 0.5 * (1 + m) * math.log(1 + m) - 0.5 * (1 - m) * math.log(1 - m)


def _paper_rates(P, s, chi, a, Lam, m):
    """dLambda/dt and dm/dt of eq:Lambda and eq:m as printed (with the tau dLambda/dt / Lambda
    term), eq:Gamma's tau gdot_pl s/(eps0 s0 Lambda), eq:Lambda_eq, eq:D_pl, eq:adot1."""
    tau = a * math.sqrt(P.rho_G / P.p)
    tau_stz = P.stz_time_factor * tau
    A = 1 - P.kappa0 * math.exp(-math.sqrt(2 * P.E * P.gamma_G / (math.pi * a)) / P.p) * (
        1 - 3 * P.p * a / P.gamma_G * P.eps_Z * (chi + 1) * Lam)
    T = math.tanh(A * P.eps0 * s / (P.p * P.eps_Z * chi)) if P.T_law == "tanh" else 1.0
    gdot_pl = 2 * P.eps0 * Lam * P.R0 * (T - m) / tau
    Gamma = tau * gdot_pl * s / (P.eps0 * P.s0 * Lam)
    dpsi = -0.5 * math.log((1 + m) / (1 - m))                       # eq:dpsidm
    Lam_eq = math.exp(-1 / chi + _psi(m) - m * dpsi) if P.Lambda_eq_law == "exact" \
        else 2 * math.exp(-1 / chi)
    kappa = P.kappa0 * math.exp(-math.sqrt(2 * P.E * P.gamma_G / (math.pi * a)) / P.p)
    adot = -kappa * gdot_pl * s * a * a / P.gamma_G
    Gt = P.rho + Gamma
    Lamdot = (Gt * (Lam_eq - Lam) + 3 * tau_stz * adot / a * Lam) / tau_stz
    mdot = (2 * P.R0 * (T - m) - Gt * m - tau_stz * Lamdot / Lam * m
            + 3 * tau_stz * adot / a * m) / tau_stz
    return Lamdot, mdot, gdot_pl


@pytest.mark.parametrize("opts", [
    dict(Lambda_eq_law="exact", T_law="tanh", rho=0.05, stz_time_factor=0.3),
    dict(Lambda_eq_law="approximate", T_law="tanh", rho=0.05),
    dict(Lambda_eq_law="exact"),
    dict(Lambda_eq_law="approximate", kappa0=0.0)])
def test_transient_laws_are_the_papers_equations(opts):
    P = Params(closure="transient", **opts)
    st = STATE
    stz = (st["Lam"], math.atanh(st["m"]))
    Lamdot, mdot, g = _paper_rates(P, st["s"], st["chi"], st["a"], st["Lam"], st["m"])
    args = (P, st["s"], st["chi"], st["a"], stz)
    assert laws.gdot_pl(*args) == pytest.approx(g, rel=1e-12)
    assert laws.Lambda_rate(*args) == pytest.approx(Lamdot, rel=1e-10)
    # mu = atanh(m): dm/dt = (1 - m^2) dmu/dt
    assert (1 - st["m"] ** 2) * laws.mu_rate(*args) == pytest.approx(mdot, rel=1e-10)
    assert laws.Lambda_eq(P, st["chi"], stz[1]) == pytest.approx(
        math.exp(-1 / st["chi"] + _psi(st["m"]) + st["m"] * math.atanh(st["m"]))
        if P.Lambda_eq_law == "exact" else 2 * math.exp(-1 / st["chi"]), rel=1e-12)


@pytest.mark.parametrize("T_law", ["unity", "tanh"])
def test_T_minus_m_without_cancellation(T_law):
    """(T - m, (T - m) cosh mu, (T - m) cosh^2 mu): the plain formula where it is accurate,
    and finite, positive values where m = tanh mu rounds to 1."""
    P = Params(closure="transient", T_law=T_law)
    s, chi, a = 20e6, 0.08, 5e-5
    x = laws._T_argument(P, s, chi, a, (1e-5, 0.0))
    T = 1.0 if T_law == "unity" else math.tanh(x)
    for mu in (-1.5, 0.0, 0.3, 2.0):
        D, Dc, Dc2 = laws.T_minus_m(P, s, chi, a, (1e-5, mu))
        ref = T - math.tanh(mu)
        assert (D, Dc, Dc2) == pytest.approx((ref, ref * math.cosh(mu), ref * math.cosh(mu) ** 2),
                                            rel=1e-12)
    # below yield m -> T: 1 - tanh(40) rounds to 0 in m, not in mu
    mu = 40.0 if T_law == "unity" else x - 0.5
    D, Dc, Dc2 = laws.T_minus_m(P, s, chi, a, (1e-5, mu))
    assert math.tanh(mu) == T                  # the plain T - m is 0 here
    assert 0 < D and np.isfinite(Dc2) and Dc2 == pytest.approx(
        0.5 * (1 + math.exp(-2 * mu)) if T_law == "unity" else math.sinh(0.5) * math.cosh(mu)
        / math.cosh(x), rel=1e-12)


def test_options_need_the_transient_closure():
    with pytest.raises(ParameterError, match="Lambda_eq_law = 'exact' needs closure='transient'"):
        Params(Lambda_eq_law="exact")
    with pytest.raises(ParameterError, match="stz_time_factor = 0.5 needs closure='transient'"):
        Params(stz_time_factor=0.5)
    with pytest.raises(ParameterError, match="closure = 'Transient': expected one of"):
        Params(closure="Transient")
    with pytest.raises(ParameterError, match="stz_time_factor = 0.0: must be > 0"):
        Params(closure="transient", stz_time_factor=0.0)


def _max_diff(ref, run, col):
    return np.max(np.abs(np.interp(ref["strain"], run["strain"], run[col]) - ref[col]))


def test_transient_closure_relaxes_to_the_quasi_stationary_one():
    """STZ time scaled down by 10 and 100: the stress and grain-size differences from the
    quasi-stationary run shrink in proportion (measured: 1.6e-3, 2.9e-4, 3.2e-5 of the peak
    stress, 1.0e-2, 5.6e-4, 8.2e-5 of a0 at factors 1, 0.1, 0.01).  tanh T with thermal noise
    rho > 0: the exchange of stability at yield is then smooth (with T = 1, rho = 0 it is not:
    next test)."""
    base = load("homogeneous-fast").with_options(T_law="tanh", rho=1e-3, end_strain=0.6,
                                                 rtol=1e-8)
    qs, _ = simulate(base)
    peak = qs["stress"].max()
    d_s, d_a = [], []
    for f in (1.0, 0.1, 0.01):
        run, _ = simulate(base.with_options(closure="transient", stz_time_factor=f))
        d_s.append(_max_diff(qs, run, "stress") / peak)
        d_a.append(_max_diff(qs, run, "a") / base.params.a0)
    assert d_s[0] > 5e-4                                  # the closure matters at f = 1
    for d in (d_s, d_a):
        assert 5 < d[0] / d[1] < 30 and 5 < d[1] / d[2] < 30, (d_s, d_a)


def test_paper_closure_delays_yield_whatever_the_stz_time():
    """T = 1, rho = 0, Lambda_eq approximated: below yield m -> 1 (mu grows like C t / tau) and
    above it mu must come back down at the same rate, so plastic flow sets in only near 2 s0 in
    the slow homogeneous run (quasi-stationary: 19.4 MPa) -- a slow passage through the
    exchange of stability, the same for a ten times shorter STZ time."""
    base = load("homogeneous-slow").with_options(closure="transient", end_strain=0.35)
    peaks = [simulate(base.with_options(stz_time_factor=f))[0]["stress"].max()
             for f in (1.0, 0.1)]
    s0 = base.params.s0
    assert 1.8 * s0 < peaks[0] < 2.2 * s0
    assert peaks[1] == pytest.approx(peaks[0], rel=0.02)


def test_compaction_work_uses_the_transient_Lambda():
    """Compaction work = p eps_Z [c0 (chi - chi0 + 3 int chi dln a) + Lambda - Lambda0] (Sec.
    VIII with the unknown's dLambda/dt), to the trapezoidal rule's error; with the exact
    eq:Lambda_eq, Lambda is far from 2 exp(-1/chi), so d/dt 2 exp(-1/chi) would not do."""
    scn = load("homogeneous-fast").with_options(closure="transient", Lambda_eq_law="exact",
                                                end_strain=0.5)
    s, _ = simulate(scn)
    P = scn.params
    chi, a, Lam = s["chi"], s["a"], s["Lambda"]
    c0_part = P.c0 * (chi[-1] - chi[0] + 3 * np.trapz(chi, np.log(a)))
    expected = P.p * P.eps_Z * (c0_part + Lam[-1] - Lam[0])
    qs_change = 2 * np.exp(-1 / chi[-1]) - 2 * np.exp(-1 / chi[0])
    assert abs(Lam[-1] - Lam[0] - qs_change) > 0.5 * abs(Lam[-1] - Lam[0])    # not the QS one
    assert s["compaction_work"][-1] == pytest.approx(expected, rel=1e-3)
    # heat from eq:Q: the first-law residual is the Lambda term the chi equation drops, here
    # of the unknown Lambda (fem_gouge.energy.predicted_residual)
    predicted = energy.predicted_residual(P, Lam[-1], Lam[0])
    assert s["first_law_residual"][-1] == pytest.approx(predicted, rel=1e-2)
