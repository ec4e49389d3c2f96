"""The finite-element solver against the independent finite-volume reference, in the suite.

fem_gouge.verification.reference (a cell-centred FV method of lines integrated by SciPy's BDF)
shares only the laws, the scenario objects and the complex steps with the FEM code: the mesh,
the forms, the vertex quadrature, the bordered Newton solver for the uniform stress, the time
stepper and the outputs are all the FEM's own.  benchmarks/work_precision.py compares the two,
but only when someone runs it; until now no test did (issue 15, item 6).

Both bands of the paper with breakage, to strain 0.3 (past the stress peak and the
grain-splitting burst), the FEM at each scenario's default mesh and tolerance (32 cells, rtol
2e-4 / 5e-4) against the FV at 200 cells, rtol 1e-6 (its own errors: stress <= 2e-4, a_center
<= 1.4e-4; fem_gouge/verification/reference.py).  Measures as in benchmarks/README.md:

    err_s      max over the FEM's accepted steps of |s - s_FV| / max s_FV (FV interpolated)
    err_a@g    |a_center / a_center_FV - 1| at strain g (a_center = a(y = 0))
    err_chi@g  the same for chi_center, at strains where chi(0) is still evolving (at 0.25 and
               beyond it sits at chi_hat0 in both codes, a comparison that tells nothing)
    err_bw@g   the same for the band width (full width at half maximum of gdot_pl)

TOLERANCES are ~3x the differences measured on this machine (in the comments); a wrong
discretisation or a change of the default mesh that costs accuracy fails them.
"""
import numpy as np
import pytest

from fem_gouge import runner, scenario
from fem_gouge.verification.reference import solve_reference

END = 0.3
A_STRAINS = (0.2, 0.25, 0.3)
CHI_STRAINS = {"disorder-limited": (0.13, 0.14, 0.15),
               "diffusion-limited": (0.15, 0.18, 0.2)}
BW_STRAINS = (0.25, 0.3)
FV = dict(n_cells=200, rtol=1e-6, atol=1e-8)

# measured (FEM default mesh vs FV 200 cells rtol 1e-6; in the comments), then the tolerance
TOLERANCES = {
    "disorder-limited": {
        "err_s": 2.5e-3,                                                  # 8.5e-4
        "err_a@0.2": 6e-3, "err_a@0.25": 1.5e-3, "err_a@0.3": 1.8e-3,     # 2.2e-3, 5.2e-4, 6.3e-4
        "err_chi@0.13": 1.2e-4, "err_chi@0.14": 3e-4, "err_chi@0.15": 1.5e-3,  # 3.9e-5, 1.1e-4, 5.1e-4
        "err_bw@0.25": 7e-2, "err_bw@0.3": 2.5e-2,                        # 2.6e-2, 8.2e-3
    },
    "diffusion-limited": {
        "err_s": 1.5e-3,                                                  # 5.4e-4
        "err_a@0.2": 7e-4, "err_a@0.25": 5e-3, "err_a@0.3": 1e-3,         # 2.5e-4, 1.9e-3, 3.6e-4
        "err_chi@0.15": 4e-4, "err_chi@0.18": 1e-3, "err_chi@0.2": 4e-3,  # 1.4e-4, 3.6e-4, 1.4e-3
        "err_bw@0.25": 5e-3, "err_bw@0.3": 4e-3,                          # 1.6e-3, 1.4e-3
    },
}


def differences(name):
    """The error measures of the module docstring, FEM against FV, and the two runs."""
    checks = tuple(sorted(set(A_STRAINS + CHI_STRAINS[name] + BW_STRAINS)))
    scn = scenario.load(name).with_options(end_strain=END, profiles=(), output_strains=checks,
                                           plots=False)
    series, _ = runner.simulate(scn)
    fv = solve_reference(scn, strains=np.linspace(0.0, END, 601), profile_strains=(), **FV)
    assert fv.success, fv.message
    strain = series["strain"]

    def fem_at(g, key):
        i = int(np.argmin(np.abs(strain - g)))
        assert abs(strain[i] - g) <= 1e-9 * g, f"strain {g} is not an output strain of the run"
        return float(series[key][i])

    err = {"err_s": float(np.max(np.abs(series["stress"] - np.interp(strain, fv.strain, fv.stress)))
                          / np.max(fv.stress))}
    for tag, key, strains in (("a", "a_center", A_STRAINS), ("chi", "chi_center", CHI_STRAINS[name]),
                              ("bw", "band_width", BW_STRAINS)):
        for g in strains:
            err[f"err_{tag}@{g:g}"] = abs(fem_at(g, key) / fv.at(g, key) - 1.0)
    return scn, series, fv, err


@pytest.mark.parametrize("name", list(TOLERANCES))
def test_fem_matches_the_finite_volume_reference(name):
    scn, series, fv, err = differences(name)
    tol = TOLERANCES[name]
    assert set(err) == set(tol)
    bad = {k: f"{v:.2e} > {tol[k]:.1e}" for k, v in err.items() if not v <= tol[k]}
    assert not bad, f"{name}: FEM and FV differ: {bad}"
    # the comparison is not trivial: both went through the peak and the grains broke
    P = scn.params
    assert fv.stress.max() > P.s0 and fv.stress[-1] < 0.99 * fv.stress.max()
    assert fv.at(END, "a_center") < 0.2 * P.a0
    # and chi(0) is still on its way to chi_hat0 at the first chi strain
    assert all(fv.at(g, "chi_center") < 0.99 * P.chi_hat0 for g in CHI_STRAINS[name])
