"""Scalar observables of a band run, from its series (what `fem-gouge sensitivity` and a
calibration compare): OBSERVABLES names them, compute() evaluates them; and the observables of
a 2-D layer's nodal fields (bands on the mid-plane, area shares; at the end).

    peak_stress          max s(t)                                          Pa
    peak_strain          the strain gdot t at that maximum                  1
    steady_stress        s at the end strain (0.5 in the paper's bands: past the peak, near the
                         steady flow stress)                                Pa
    stress_drop          peak_stress - steady_stress                        Pa
    a_center_<g>         grain size a at y = 0 at strain g (0.3 and 0.5)    m
    a_edge_<g>           grain size a at y = L at strain g                  m
    band_width           width of the plastic band at the end strain: the measure of
                         {y : gdot_pl > max gdot_pl / 2} (fem_gouge.widths) m
    comminuted_width     width of the comminuted zone at the end strain: the measure of
                         {y : a < a0 / 2} (fem_gouge.widths)                m
    fracture_share       fracture energy / plastic work, accumulated to the end strain
                         (Sec. VIII, fem_gouge.energy)                      1
    compaction           volume compaction -dV/V0 at the end strain: -(compaction work)/p
                         (Sec. VIII; what demos/paper_numbers.py reports)   1

Values at a strain g are the series interpolated linearly in strain; the band scenarios' steps
land on their profile strains (0.1, ..., 0.5), so at those strains they are the step's values.
A strain beyond the end of the run is refused.

Observables of a 2-D layer's nodal fields (fields.xdmf read back, e.g. by
fem_gouge.render.read_fields; demos/elastic_random.py, demos/elastic_layer.py):

    midplane(points)                     the nodes on the mid-plane y = 0 (to 1e-9 of the
                                         mesh's extent)
    flowing_zones(x, rate, threshold)    the bands crossing a line (the mid-plane y = 0): the
                                         maximal runs of consecutive nodes, in x order, whose
                                         rate exceeds the threshold; one row (start, end, peak)
                                         each: the x of its first and last node and of its
                                         largest rate.  Their number is the band count.
    local_maxima(x, f)                   the x of the strict local maxima of f along a line
                                         (an end node counts when above its one neighbour)
    area_fraction(points, triangles, mask)   the share of the layer's area where a nodal
                                         condition holds, weighted by the vertex rule (each
                                         node a third of the area of its triangles)
"""
from __future__ import annotations

import numpy as np

from .params import ParameterError

GRAIN_STRAINS = (0.3, 0.5)
OBSERVABLES = (("peak_stress", "peak_strain", "steady_stress", "stress_drop")
               + tuple(f"a_{where}_{g:g}" for g in GRAIN_STRAINS for where in ("center", "edge"))
               + ("band_width", "comminuted_width", "fracture_share", "compaction"))
UNITS = {"peak_stress": "Pa", "peak_strain": "1", "steady_stress": "Pa", "stress_drop": "Pa",
         "band_width": "m", "comminuted_width": "m", "fracture_share": "1", "compaction": "1",
         **{name: "m" for name in OBSERVABLES if name.startswith("a_")}}


def at_strain(series: dict, column: str, strain: float) -> float:
    """series[column] at this strain (linear in strain between steps)."""
    g = series["strain"]
    if not g[0] <= strain <= g[-1] * (1 + 1e-12):
        raise ParameterError(f"observable at strain {strain:g}: the run ends at strain "
                             f"{g[-1]:g}")
    return float(np.interp(strain, g, series[column]))


def compute(result) -> dict:
    """{name: value} of OBSERVABLES for a finished band run: a fem_gouge.batch.BatchResult (or
    anything with .series and .scenario); NaN for every one if the run failed."""
    if result.series is None:
        return dict.fromkeys(OBSERVABLES, float("nan"))
    return from_series(result.series, result.scenario)


def from_series(series: dict, scn) -> dict:
    """OBSERVABLES of a band run's series (runner.simulate, or series.csv read back) of the
    scenario scn (whose pressure p converts the compaction work)."""
    s = series["stress"]
    i = int(np.argmax(s))
    end = {c: float(series[c][-1]) for c in ("stress", "band_width", "comminuted_width",
                                             "fracture_energy", "plastic_work",
                                             "compaction_work")}
    out = dict(peak_stress=float(s[i]), peak_strain=float(series["strain"][i]),
               steady_stress=end["stress"], stress_drop=float(s[i]) - end["stress"])
    for g in GRAIN_STRAINS:
        for where in ("center", "edge"):
            out[f"a_{where}_{g:g}"] = at_strain(series, f"a_{where}", g)
    work = end["plastic_work"]
    out.update(band_width=end["band_width"], comminuted_width=end["comminuted_width"],
               fracture_share=end["fracture_energy"] / work if work > 0 else float("nan"),
               compaction=-end["compaction_work"] / scn.params.p)
    return {name: out[name] for name in OBSERVABLES}


def _line_order(x, *fields):
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or any(np.shape(f) != x.shape for f in fields):
        raise ParameterError(f"a line needs one value per node: x has shape {x.shape}, the "
                             f"fields {[np.shape(f) for f in fields]}")
    order = np.argsort(x, kind="stable")
    return (x[order],) + tuple(np.asarray(f, dtype=float)[order] for f in fields)


def midplane(points) -> np.ndarray:
    """Boolean mask of the nodes (points (n, 2+)) on the mid-plane y = 0, to 1e-9 of the
    mesh's extent."""
    points = np.asarray(points, dtype=float)
    return np.abs(points[:, 1]) <= 1e-9 * np.ptp(points[:, :2])


def flowing_zones(x, rate, threshold: float) -> np.ndarray:
    """(n, 3) array of the flowing zones along a line (module docstring): the nodes at x (any
    order), rate at each; rows (start, end, peak) in increasing x.  A zone is only as resolved
    as the nodes: one narrower than their spacing may be missed, and one node below the
    threshold splits a zone in two."""
    x, rate = _line_order(x, rate)
    edges = np.flatnonzero(np.diff(np.r_[0, (rate > threshold).astype(np.int8), 0]))
    zones = [(x[i], x[j - 1], x[i + int(np.argmax(rate[i:j]))])
             for i, j in zip(edges[0::2], edges[1::2])]
    return np.array(zones, dtype=float).reshape(-1, 3)


def local_maxima(x, f) -> np.ndarray:
    """The x (increasing) of the strict local maxima of f at the nodes x of a line (any order);
    an end node counts when it is above its one neighbour."""
    x, f = _line_order(x, f)
    if x.size < 2:
        return x.copy()
    padded = np.r_[-np.inf, f, -np.inf]
    return x[(f > padded[:-2]) & (f > padded[2:])]


def area_fraction(points, triangles, mask) -> float:
    """The share of the area of a triangle mesh (points (n, 2+), triangles (m, 3) node indices)
    where the nodal condition mask (n booleans) holds, by the vertex rule."""
    points, triangles = np.asarray(points, dtype=float), np.asarray(triangles)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (len(points),) or triangles.ndim != 2 or triangles.shape[1] != 3:
        raise ParameterError(f"area_fraction: {len(points)} points need as many mask values "
                             f"(got shape {mask.shape}) and triangles of 3 nodes (got shape "
                             f"{triangles.shape})")
    p = points[triangles, :2]
    area = 0.5 * np.abs(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))
    weight = np.bincount(triangles.ravel(), weights=np.repeat(area / 3.0, 3),
                         minlength=len(points))
    return float(weight[mask].sum() / weight.sum())
