"""The 2-D gouge layer [0, W] x [-L, L] (issue 5): its initial perturbation along x (the series
and profiles along the mid-line x = W/2 are fem_gouge.band_outputs.MidLine's).  The equations
are the 1-D ones of fem_gouge.forms, unchanged: grad/dot make them dimension independent, the
chi and a laws are pointwise, and the stress stays one uniform unknown driven by the domain mean of gdot_pl
(eq:sdot2) -- the thin-layer assumption: the layer is thin against the elastic surroundings,
whose loading is uniform along x.

Initial compactivity (eq:x_init extruded along x, its sech term modulated):

    chi(x, y, 0) = chibar + chip sech(k y / L) (1 + amplitude p(x - x_0))

    perturbation 'none'    p = 0
                 'cosine'  p = cos(k_x (x - x_0 - x_c))   (k_x: option wavenumber; x_c: option
                           center, by default W/2: a crest on the mid-line x = W/2, where
                           the series and profiles are taken)
                 'random'  p = sum_m sqrt(S_m) (alpha_m cos(q_m x) + beta_m sin(q_m x)) / norm,
                           q_m = pi m / W, m = 1..M, S_m = exp(-q_m^2 ell^2 / 4), alpha_m, beta_m
                           standard normal from numpy's default_rng(seed), norm^2 = sum S_m:
                           a smooth stationary field of unit variance and covariance
                           ~ exp(-dx^2 / ell^2) (ell: option correlation_length); a function of
                           the coordinate only, so identical on any number of ranks.
                 'gaussian' p = exp(-(x - x_0 - x_c)^2 / ell^2): one weak spot at x_c (by
                           default W/2, on the mid-line; ell: option correlation_length, here
                           the spot's half-width)

A periodic layer (elastic layer, ends = 'periodic') has a periodic p: 'random' with
q_m = 2 pi m / W (period W), 'gaussian' with x - x_0 - x_c taken modulo W into [-W/2, W/2) (the
spot and its images); a 'cosine' must have a whole number of periods on W (fem_gouge.scenario
checks it).
"""
from __future__ import annotations

import math

import numpy as np
from mpi4py import MPI

from . import compat
from .params import ParameterError

SPECTRUM_CUTOFF = 1e-16     # modes with S_m below this times S_0 are dropped
MAX_MODES = 100_000


def x_extent(mesh) -> tuple[float, float]:
    """(min x, max x) over the whole mesh (collective)."""
    x = mesh.geometry.x[:, 0]
    comm = compat.mesh_comm(mesh)
    lo = comm.allreduce(float(x.min()) if x.size else np.inf, op=MPI.MIN)
    hi = comm.allreduce(float(x.max()) if x.size else -np.inf, op=MPI.MAX)
    return lo, hi


def random_field(x, W: float, correlation_length: float, seed: int,
                 periodic: bool = False) -> np.ndarray:
    """The 'random' p(x) of the module docstring at the coordinates x (measured from x_0);
    periodic: of period W."""
    ell = float(correlation_length)
    q_max = 2.0 * math.sqrt(-math.log(SPECTRUM_CUTOFF)) / ell
    half_waves = 2.0 if periodic else 1.0        # q_m = half_waves pi m / W
    M = max(1, math.ceil(q_max * W / (half_waves * math.pi)))
    if M > MAX_MODES:
        raise ParameterError(f"correlation_length = {ell:g}: {M} Fourier modes on W = {W:g}; "
                             f"at most {MAX_MODES}")
    q = half_waves * math.pi * np.arange(1, M + 1) / W
    amp = np.exp(-(q * ell) ** 2 / 8.0)                  # sqrt(S_m)
    rng = np.random.default_rng(int(seed))
    alpha, beta = rng.standard_normal(M), rng.standard_normal(M)
    x = np.asarray(x, dtype=float)
    phase = np.outer(x, q)
    # a row-wise sum (not a BLAS product, whose rounding depends on the number of rows), so
    # that each value is bitwise the same however the points are split over ranks
    p = (np.cos(phase) * (amp * alpha) + np.sin(phase) * (amp * beta)).sum(axis=1)
    return p / math.sqrt(float(np.sum(amp ** 2)))


def center(ini, W: float) -> float:
    """x_c of the cosine crest or the gaussian spot, from the left edge: option center, W/2 when
    it is not set."""
    return 0.5 * W if math.isnan(ini.center) else float(ini.center)


def perturbation(ini, x, W: float, periodic: bool = False) -> np.ndarray:
    """p(x) of the scenario's [initial] table at x measured from the left edge (periodic: of
    period W)."""
    if ini.perturbation == "cosine":
        return np.cos(ini.wavenumber * (np.asarray(x, dtype=float) - center(ini, W)))
    if ini.perturbation == "random":
        return random_field(x, W, ini.correlation_length, ini.seed, periodic)
    if ini.perturbation == "gaussian":
        d = np.asarray(x, dtype=float) - center(ini, W)
        if periodic:
            d = np.mod(d + 0.5 * W, W) - 0.5 * W
        return np.exp(-(d / ini.correlation_length) ** 2)
    return np.zeros(np.shape(x))


def modulation(ini, mesh, x, periodic: bool = False) -> np.ndarray | float:
    """1 + amplitude p(x - x_0) at the node x-coordinates x of a 2-D layer mesh (1.0 without a
    perturbation; periodic: p of period W); ParameterError if it is negative somewhere (chi
    would drop below chibar) or if a perturbation is asked for on a 1-D mesh.  Collective on
    2-D meshes."""
    if ini.perturbation == "none" or ini.amplitude == 0.0:
        return 1.0
    if compat.gdim(mesh) != 2:
        raise ParameterError(f"perturbation = {ini.perturbation!r} needs a 2-D layer "
                             "(kind = 'layer')")
    x0, x1 = x_extent(mesh)
    m = 1.0 + ini.amplitude * perturbation(ini, np.asarray(x) - x0, x1 - x0, periodic)
    low = compat.mesh_comm(mesh).allreduce(float(m.min()) if m.size else np.inf, op=MPI.MIN)
    if low < 0.0:
        raise ParameterError(f"amplitude = {ini.amplitude:g}: 1 + amplitude p(x) reaches "
                             f"{low:.3g} < 0; lower it")
    return m
