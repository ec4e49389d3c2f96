"""Mesh convergence of the elastic layer's weak-spot scene (scenario elastic-weak-spot: the mirror
half [0, 4 L] of the periodic 8 L layer, the spot at x = 0), for h_max = 4 h_min and h_min
halved from mesh to mesh:

    arrival    the time at which the tip (series column tip: how far from the spot gdot_pl > gdot
               reaches along y = 0) first reaches each distance of ARRIVALS
    band width at x = W/2 (series column band_width: half the maximum along that line) and the
               integral band width (series column integral_band_width: 2 L <gdot_pl>^2 /
               <gdot_pl^2> over the layer) at each strain of STRAINS
    the peak stress (the mean traction on y = +-L) and the stress at the end

    .venv/bin/python benchmarks/elastic_convergence.py --h-min 0.1 0.05
    mpirun -n 2 .venv/bin/python benchmarks/elastic_convergence.py --h-min 0.025

One JSON line per mesh on stdout (wall time, steps, cells, the numbers above).
"""
import argparse
import json
import time

import numpy as np
from mpi4py import MPI

from fem_gouge import scenario
from fem_gouge.elastic import ElasticLayerProblem
from fem_gouge.runner import simulate

ARRIVALS = (0.25, 0.5, 1.0, 2.0, 3.9)      # m from the spot
STRAINS = (0.2, 0.25, 0.3)


def arrival_times(series: dict) -> dict:
    """{distance: first time the tip reaches it} (None if it never does)."""
    reach = np.maximum.accumulate(series["tip"])
    t = series["time"]
    return {d: float(t[np.argmax(reach >= d)]) if reach[-1] >= d else None for d in ARRIVALS}


def run(h_min: float, rtol: float | None, end: float) -> dict:
    scn = scenario.load("elastic-weak-spot").with_options(
        h_min=h_min, h_max=4 * h_min, end_strain=end, output_every=0, output_strains=(),
        profiles=tuple(e for e in STRAINS if e < end))
    if rtol is not None:
        scn = scn.with_options(rtol=rtol)
    prob = ElasticLayerProblem(scn, comm=MPI.COMM_WORLD)
    t = time.perf_counter()
    series, stepper = simulate(scn, prob)
    e = series["strain"]
    return dict(h_min=h_min, rtol=scn.solver.rtol, ranks=MPI.COMM_WORLD.size,
                cells=prob.stats()["cells"], wall_s=time.perf_counter() - t,
                steps=stepper.state.steps, arrival=arrival_times(series),
                **{col: {g: float(np.interp(g, e, series[col])) for g in STRAINS if g <= end}
                   for col in ("band_width", "integral_band_width")},
                peak_stress=float(series["stress"].max()),
                end_stress=float(series["stress"][-1]))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--h-min", nargs="+", type=float, default=[0.1, 0.05])
    parser.add_argument("--rtol", type=float, help="the stepper's rtol (the scenario's: 1e-4)")
    parser.add_argument("--end", type=float, default=max(STRAINS))
    args = parser.parse_args()
    for h in args.h_min:
        row = run(h, args.rtol, args.end)
        if MPI.COMM_WORLD.rank == 0:
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
