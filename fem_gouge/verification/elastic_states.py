"""States of the elastic layer (fem_gouge.elastic) made from a 1-D band run: the band's
x-invariant extension, for checks and benchmarks that need a layer with a band across it
without stepping the layer through the peak (tests/test_elastic_krylov.py,
benchmarks/elastic_scaling.py).

    band = BandProblem(scn); simulate(scn, band)         # to a strain past the peak
    prob.set_state(banded_state(prob, band.profile(), band.stress))

The x-invariant state (docs/layer.md "The reduction to the 1-D band"): chi and a of the band
at each node's y, w(y) = s y / G + int_0^y gamma_y dy' with gamma_y the band's plastic strain,
and in each cell gamma_pl = grad w - (0, s/G) of the cell's P1 w, so that tau = (0, s) in
every cell exactly: the layer is in equilibrium at the band's stress and flows in the band.
"""
from __future__ import annotations

import numpy as np

from .. import compat


def banded_state(prob, profile: dict, stress: float) -> np.ndarray:
    """The x-invariant state of ElasticLayerProblem `prob` (its state layout; triangles) from
    a band's profile (y, chi, a, plastic_strain at its nodes; BandProblem.profile()) and
    stress (Pa)."""
    fm, b, G = prob.forms, prob.blocks, prob.P.G
    if compat.cell_name(prob.mesh) != "triangle":
        raise ValueError("banded_state needs a triangle mesh")
    y = profile["y"]
    state = prob.state()

    def y_of(name):
        Vi = fm.sub[name][0]
        return compat.dof_coordinates(Vi)[:compat.owned_nodes(Vi), 1]

    state[b["chi"]] = np.interp(y_of("chi"), y, profile["chi"])
    if fm.evolve_a:
        state[b["a"]] = np.interp(y_of("a"), y, profile["a"])
    g = profile["plastic_strain"]
    slip = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(y))])
    slip -= np.interp(0.0, y, slip)                   # int_0^y gamma_y dy'
    Vw, Vg = fm.sub["w"][0], fm.sub["gamma"][0]
    xy = compat.dof_coordinates(Vw)[:, :2]            # every local node (owned and ghost)
    w = stress * xy[:, 1] / G + np.interp(xy[:, 1], y, slip)
    state[b["w"]] = w[:compat.owned_nodes(Vw)]
    # the P1 gradient of w in each local triangle, written to the owned cells' gamma_pl
    cells = compat.cell_dofs_array(Vw).reshape(-1, 3)
    X = xy[cells]
    edges = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]], axis=1)
    dw = np.stack([w[cells[:, 1]] - w[cells[:, 0]], w[cells[:, 2]] - w[cells[:, 0]]], axis=1)
    grad = np.linalg.solve(edges, dw[..., None])[..., 0]
    gamma = np.zeros((compat.owned_nodes(Vg), 2))
    node = compat.cell_dofs_array(Vg)
    own = node < len(gamma)
    gamma[node[own]] = grad[own] - [0.0, stress / G]
    state[b["gamma"]] = gamma.ravel()
    return state
