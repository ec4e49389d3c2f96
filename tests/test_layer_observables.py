"""The observables of a 2-D layer's nodal fields (fem_gouge.observables: flowing_zones,
local_maxima, area_fraction, midplane) on synthetic fields: bands counted and placed along a
shuffled line of nodes, zones touching the ends, maxima, vertex-rule area shares."""
import numpy as np
import pytest

from fem_gouge import observables
from fem_gouge.params import ParameterError


def _shuffled_line(f, n=401, W=4.0, seed=1):
    x = np.linspace(0.0, W, n)
    order = np.random.default_rng(seed).permutation(n)
    return x[order], f(x)[order]


def test_flowing_zones_count_and_place_the_bands():
    # two bands (peaks 30 and 12 at x = 1 and 2.6) over a background of 1e-3, threshold 10
    def rate(x):
        return (1e-3 + 30 * np.exp(-((x - 1.0) / 0.1) ** 2)
                + 12 * np.exp(-((x - 2.6) / 0.2) ** 2))
    x, g = _shuffled_line(rate)
    zones = observables.flowing_zones(x, g, 10.0)
    assert zones.shape == (2, 3)
    # exact extents: the nodes (spacing 0.01) inside rate > 10
    for (start, end, peak), (c, width, amp) in zip(zones, ((1.0, 0.1, 30), (2.6, 0.2, 12))):
        half = width * np.sqrt(np.log(amp / 10))
        assert start == pytest.approx(c - half, abs=0.01) and end == pytest.approx(c + half,
                                                                                   abs=0.01)
        assert peak == pytest.approx(c, abs=1e-9)
    assert observables.flowing_zones(x, g, 40.0).shape == (0, 3)


def test_flowing_zones_at_the_ends_and_split_by_one_node():
    x = np.linspace(0.0, 1.0, 11)
    g = np.array([5, 5, 0, 0, 5, 0, 5, 5, 0, 5, 9], dtype=float)
    zones = observables.flowing_zones(x[::-1], g[::-1], 1.0)
    np.testing.assert_allclose(zones, [[0.0, 0.1, 0.0], [0.4, 0.4, 0.4], [0.6, 0.7, 0.6],
                                       [0.9, 1.0, 1.0]], atol=1e-12)
    with pytest.raises(ParameterError, match="one value per node"):
        observables.flowing_zones(x, g[:-1], 1.0)


def test_local_maxima_include_the_ends():
    x, f = _shuffled_line(lambda x: np.cos(2 * np.pi * x / 1.6), n=161, W=4.0)
    np.testing.assert_allclose(observables.local_maxima(x, f), [0.0, 1.6, 3.2], atol=1e-12)
    x = np.linspace(0, 1, 5)
    np.testing.assert_allclose(observables.local_maxima(x, [0, 1, 1, 0, 2]), [1.0])


def test_area_fraction_is_the_vertex_rule():
    # the unit square as two triangles: the vertex rule gives nodes 0 and 2 (on the diagonal)
    # a third of the area each, nodes 1 and 3 a sixth
    points = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    tri = np.array([[0, 1, 2], [0, 2, 3]])
    assert observables.area_fraction(points, tri, [True, False, False, False]) == \
        pytest.approx(1 / 3)
    assert observables.area_fraction(points, tri, [False, True, False, True]) == \
        pytest.approx(1 / 3)
    # a structured mesh of [0, 2] x [-1, 1], cells of different sizes: the share of x < 0.5
    x = np.r_[np.linspace(0, 1, 9), np.linspace(1, 2, 3)[1:]]
    y = np.linspace(-1, 1, 5)
    X, Y = np.meshgrid(x, y, indexing="ij")
    points = np.c_[X.ravel(), Y.ravel()]
    idx = np.arange(len(points)).reshape(len(x), len(y))
    tri = np.concatenate([np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()],
                          np.c_[idx[:-1, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]])
    # along x the vertex weights are the trapezoidal ones: x = 0 .. 0.375 by 0.125 -> 3.5 h
    frac = observables.area_fraction(points, tri, points[:, 0] < 0.45)
    assert frac == pytest.approx(3.5 * 0.125 / 2.0)
    with pytest.raises(ParameterError, match="mask values"):
        observables.area_fraction(points, tri, [True])


def test_midplane():
    points = np.array([[0.0, -1.0], [0.5, 0.0], [1.0, 1e-12], [2.0, 1e-3]])
    np.testing.assert_array_equal(observables.midplane(points), [False, True, True, False])
