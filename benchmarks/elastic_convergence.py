"""Mesh convergence of the elastic layer's weak-spot scene (scenario elastic-weak-spot: the mirror
half [0, 4 L] of the periodic 8 L layer, the spot at x = 0), for h_max = 4 h_min and h_min
halved from mesh to mesh (h_min in |y| < fine_width, the scenario's unless --fine-width):

    arrival    the time at which the tip (series column tip: how far from the spot gdot_pl > gdot
               reaches along y = 0) first reaches each distance of ARRIVALS
    band width at x = W/2 (series column band_width: half the maximum along that line), the
               integral band width (series column integral_band_width: 2 L <gdot_pl>^2 /
               <gdot_pl^2> over the layer) and the comminuted width at x = W/2 (series column
               comminuted_width: a < a0/2) at each strain of STRAINS; at the end the integral
               width over each part of REGIONS (from the nodal gdot_pl, lumped)
    the peak stress (the mean traction on y = +-L) and the stress at the end

    .venv/bin/python benchmarks/elastic_convergence.py --h-min 0.1 0.05
    mpirun -n 2 .venv/bin/python benchmarks/elastic_convergence.py --h-min 0.025

The mesh is the scenario's: triangles in columns h_min wide (columns = true: every vertical line
of nodes is the graded 1-D mesh).  --set name=value: any other scenario option, e.g.
amplitude=0 (no spot: the x-invariant layer, whose band is the 1-D band's), columns=false
(unstructured isotropic triangles), cell_type=quadrilateral (quadrilaterals in columns).

One JSON line per mesh on stdout (wall time, steps, cells, the numbers above).
"""
import argparse
import json
import time

import numpy as np
from mpi4py import MPI

from fem_gouge import compat, scenario
from fem_gouge.elastic import ElasticLayerProblem
from fem_gouge.runner import simulate
from fem_gouge.widths import integral_width

ARRIVALS = (0.25, 0.5, 1.0, 2.0, 3.9)      # m from the spot
STRAINS = (0.2, 0.25, 0.3)
REGIONS = ((0.0, 1.0), (1.0, 2.0), (2.0, 4.0))     # x ranges, m
WIDTHS = ("band_width", "integral_band_width", "comminuted_width")


def arrival_times(series: dict) -> dict:
    """{distance: first time the tip reaches it} (None if it never does)."""
    reach = np.maximum.accumulate(series["tip"])
    t = series["time"]
    return {d: float(t[np.argmax(reach >= d)]) if reach[-1] >= d else None for d in ARRIVALS}


def region_widths(prob: ElasticLayerProblem) -> dict:
    """{"x0-x1": 2 L <g>^2 / <g^2> over x0 <= x < x1} of the nodal gdot_pl g (lumped means:
    the forms' vertex-rule mass of the chi nodes, the P1 space of g)."""
    fm = prob.forms
    n = compat.owned_nodes(fm.Q)
    x = compat.dof_coordinates(fm.Q)[:n, 0]
    m = fm.lumped_mass[fm.owned("chi")]
    gv = compat.values(prob.outputs.output_fields()["gdot_pl"])[:n]
    out = {}
    for x0, x1 in REGIONS:
        s = (x >= x0) & (x < x1)
        sums = prob.comm.allreduce(np.array([m[s].sum(), (m[s] * gv[s]).sum(),
                                             (m[s] * gv[s] ** 2).sum()]), op=MPI.SUM)
        out[f"{x0:g}-{x1:g}"] = integral_width(2.0 * prob.L, sums[1] / sums[0], sums[2] / sums[0])
    return out


def run(h_min: float, end: float, options: dict) -> dict:
    scn = scenario.load("elastic-weak-spot").with_options(
        h_min=h_min, h_max=4 * h_min, end_strain=end, output_every=0, output_strains=(),
        profiles=tuple(e for e in STRAINS if e < end), **options)
    prob = ElasticLayerProblem(scn, comm=MPI.COMM_WORLD)
    t = time.perf_counter()
    series, stepper = simulate(scn, prob)
    e = series["strain"]
    return dict(h_min=h_min, fine_width=scn.mesh.fine_width, rtol=scn.solver.rtol,
                cell_type=scn.mesh.cell_type, columns=scn.mesh.columns, options=options,
                ranks=MPI.COMM_WORLD.size, cells=prob.stats()["cells"],
                wall_s=time.perf_counter() - t, steps=stepper.state.steps,
                arrival=arrival_times(series),
                **{col: {g: float(np.interp(g, e, series[col])) for g in STRAINS if g <= end}
                   for col in WIDTHS},
                integral_band_width_end_by_x=region_widths(prob),
                peak_stress=float(series["stress"].max()),
                end_stress=float(series["stress"][-1]))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--h-min", nargs="+", type=float, default=[0.1, 0.05])
    parser.add_argument("--rtol", type=float, help="the stepper's rtol (the scenario's: 1e-3)")
    parser.add_argument("--end", type=float, default=max(STRAINS))
    parser.add_argument("--fine-width", type=float,
                        help="half-width of the zone meshed at h_min (the scenario's: 0.6 m)")
    parser.add_argument("--set", nargs="+", default=[], metavar="NAME=VALUE",
                        help="other scenario options, parsed as fem-gouge run --set parses them")
    args = parser.parse_args()
    options = scenario.parse_overrides(args.set)
    for name, value in (("rtol", args.rtol), ("fine_width", args.fine_width)):
        if value is not None:
            options[name] = value
    for h in args.h_min:
        row = run(h, args.end, options)
        if MPI.COMM_WORLD.rank == 0:
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
