"""The initial perturbation along x of a 2-D layer (fem_gouge.layer): cosine mode, seeded random
field (deterministic, unit variance, Gaussian covariance), validation."""
import numpy as np
import pytest
from mpi4py import MPI

from fem_gouge import compat, layer, scenario
from fem_gouge.band import BandProblem
from fem_gouge.mesh import layer_mesh
from fem_gouge.params import ParameterError


def test_random_field_is_seed_deterministic_smooth_and_of_unit_variance():
    x = np.linspace(0.0, 2.0, 401)
    p = layer.random_field(x, 2.0, 0.1, seed=7)
    np.testing.assert_array_equal(p, layer.random_field(x, 2.0, 0.1, seed=7))
    assert not np.allclose(p, layer.random_field(x, 2.0, 0.1, seed=8))
    # a function of the coordinate only: any subset of points gets the same values
    np.testing.assert_array_equal(layer.random_field(x[::7], 2.0, 0.1, seed=7), p[::7])
    samples = np.array([layer.random_field(x, 2.0, 0.1, seed=s) for s in range(400)])
    assert abs(samples.var() - 1.0) < 0.05 and abs(samples.mean()) < 0.05
    # covariance exp(-dx^2/ell^2): at dx = ell about exp(-1), at 3 ell about 0
    i, j1, j3 = 100, 120, 160                 # dx = 0.1 and 0.3
    cov1 = np.mean(samples[:, i] * samples[:, j1])
    cov3 = np.mean(samples[:, i] * samples[:, j3])
    assert abs(cov1 - np.exp(-1.0)) < 0.1 and abs(cov3) < 0.1


def test_cosine_modulates_the_sech_term():
    scn = scenario.load("layer-2d").with_options(nx=8, h_min=0.05, h_max=0.1, amplitude=0.3,
                                                 wavenumber=5.0)
    prob = BandProblem(scn, comm=MPI.COMM_WORLD)
    xy = compat.dof_coordinates(prob.forms.V)
    ini = scn.initial
    chi = compat.values(prob.forms.u)[0::prob.bs]
    expect = ini.chibar + ini.chip * (1 + 0.3 * np.cos(5.0 * (xy[:, 0] - 0.25))) / np.cosh(
        ini.k * xy[:, 1] / scn.mesh.L)
    np.testing.assert_allclose(chi, expect, rtol=1e-14)


def test_center_moves_the_gaussian_spot_and_must_lie_on_the_layer():
    x = np.linspace(0.0, 4.0, 81)
    spot = scenario.load("layer-2d").with_options(perturbation="gaussian", amplitude=1.0,
                                                  correlation_length=0.25)
    np.testing.assert_allclose(layer.perturbation(spot.initial, x, 4.0),
                               np.exp(-((x - 2.0) / 0.25) ** 2), rtol=1e-14)   # W/2
    at_end = spot.with_options(center=0.0).initial
    np.testing.assert_allclose(layer.perturbation(at_end, x, 4.0),
                               np.exp(-(x / 0.25) ** 2), rtol=1e-14)
    with pytest.raises(ParameterError, match="center = 9 m lies beyond the layer's end"):
        scenario.load("elastic-weak-spot").with_options(W=4.0, center=9.0)


def test_bad_perturbations_are_clear_errors():
    mesh = layer_mesh(MPI.COMM_WORLD, W=0.5, h_min=0.05, h_max=0.1, nx=4)
    ini = scenario.load("layer-2d").initial
    with pytest.raises(ParameterError, match="amplitude"):
        layer.modulation(ini.__class__(perturbation="cosine", amplitude=1.5,
                                       wavenumber=2 * np.pi / 0.5), mesh,
                         mesh.geometry.x[:, 0])
    with pytest.raises(ParameterError, match="2-D layer"):
        BandProblem(scenario.load("disorder-limited").with_options(
            h_min=0.05, h_max=0.1, perturbation="cosine", amplitude=0.1))
    with pytest.raises(ParameterError, match="perturbation"):
        scenario.load("layer-2d").with_options(perturbation="sine")
