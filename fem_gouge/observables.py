"""Scalar observables of a band run, from its series (what `fem-gouge sensitivity` and a
calibration compare): OBSERVABLES names them, compute() evaluates them.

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
