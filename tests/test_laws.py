"""The constitutive laws: the paper's numbers, the stable root of eq:m_eq, the VFT inversion, and
the same values through NumPy and through UFL (one written law serves both)."""
import math

import numpy as np
import pytest

from fem_gouge import laws
from fem_gouge.params import Params, ParameterError

P = Params()


def test_grain_scale_numbers_of_the_paper():
    assert laws.tau(P, P.a0) == pytest.approx(8e-7, rel=1e-12)           # Sec. VIII
    assert laws.p_th(P, P.a0) == pytest.approx(math.sqrt(2 * 70e9 / (math.pi * 1e-4)))
    assert laws.kappa(P, P.a0) == pytest.approx(0.1 * math.exp(-laws.p_th(P, P.a0) / 25e6))


def test_m_eq_is_the_stable_root_of_the_stationary_m_equation():
    Pt = P.replace(T_law="tanh", rho=0.05)
    s, chi, a = np.array([5e6, 14e6, 15e6, 16e6, 30e6]), 0.1, P.a0
    T = laws.T(Pt, s, chi, a)
    m = T - laws.T_minus_m_eq(Pt, s, chi, a)
    C = laws.C(Pt, s)
    residual = 2 * C * (T - m) * (1 - m * s / Pt.s0) - m * Pt.rho           # eq:m_eq's parent
    np.testing.assert_allclose(residual, 0.0, atol=1e-15)
    assert np.all(m * s / Pt.s0 <= 1.0)      # the root on the stable branch


def test_m_eq_tends_to_the_exchange_of_stability_form_as_rho_vanishes():
    """The difference vanishes at least like sqrt(rho) (the two roots cross at yield) and
    is below 1e-8 for rho = 1e-12."""
    s = np.linspace(1e6, 40e6, 50)
    exact = laws.T_minus_m_eq(P.replace(T_law="tanh"), s, 0.1, P.a0)
    diffs = [np.max(abs(laws.T_minus_m_eq(P.replace(T_law="tanh", rho=rho), s, 0.1, P.a0) - exact))
             for rho in (1e-8, 1e-10, 1e-12)]
    orders = np.log10(np.array(diffs[:-1]) / np.array(diffs[1:])) / 2
    assert np.all(orders >= 0.5) and diffs[-1] < 1e-8


def test_rho_with_unit_T_is_refused():
    with pytest.raises(ParameterError, match="T_law='tanh'"):
        P.replace(rho=0.1)


VFT = dict(chi_hat_law="vft", vft_q0=1e-2, vft_A=0.5, vft_chi_hat1=0.05, vft_b=2.0,
           vft_chi_hatA=0.2)


def test_vft_inversion_satisfies_eq_vft():
    Pv = P.replace(**VFT)
    q = np.logspace(-12, -4, 9)
    x = laws.chi_hat(Pv, q)
    alpha = Pv.vft_chi_hat1 / (x - Pv.chi_hat0) * np.exp(
        -Pv.vft_b * (x - Pv.chi_hat0) / (Pv.vft_chi_hatA - Pv.chi_hat0))
    np.testing.assert_allclose(1 / q, np.exp(Pv.vft_A / x + alpha) / Pv.vft_q0, rtol=1e-10)
    assert np.all(np.diff(x) > 0)            # rate-dependent: chi_hat grows with q


def test_vft_needs_all_its_constants():
    with pytest.raises(ParameterError, match="vft_q0"):
        P.replace(chi_hat_law="vft")


def test_printed_breakage_exponent_changes_only_the_chi_source():
    Pp = P.replace(breakage_exponent="printed")
    s, chi, a = 20e6, 0.09, 5e-5
    assert laws.a_rate(Pp, s, chi, a) == laws.a_rate(P, s, chi, a)
    assert laws.kappa_chi(Pp, a) == pytest.approx(0.1 * math.exp(-1.0 / (25e6 * a)))
    assert laws.chi_source(Pp, s, chi, a) < laws.chi_source(P, s, chi, a)


@pytest.mark.parametrize("options", [{}, {"T_law": "tanh", "rho": 0.02}, VFT,
                                     {"breakage_exponent": "printed"}])
def test_ufl_and_numpy_evaluate_the_same_laws(options):
    from mpi4py import MPI
    import ufl
    from dolfinx import fem, mesh
    Px = P.replace(**options)
    domain = mesh.create_unit_interval(MPI.COMM_SELF, 1)
    values = dict(s=20e6, chi=0.09, a=5e-5)
    consts = {k: fem.Constant(domain, v) for k, v in values.items()}
    for law in (laws.gdot_pl, laws.chi_source, laws.a_rate):
        expr = law(Px, consts["s"], consts["chi"], consts["a"])
        ufl_value = fem.assemble_scalar(fem.form(expr * ufl.dx(domain)))
        assert ufl_value == pytest.approx(float(law(Px, **values)), rel=1e-12), law.__name__
