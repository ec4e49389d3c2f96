"""Mesh convergence of the elastic layer's weak-spot scene: the band width at x = W/2 and the tip
position (the largest x on y = 0 where gdot_pl > gdot, minus W/2) at chosen strains, for
h_min = h_max / 4 halved from mesh to mesh, on a shorter layer than the scenario's (W = 2 L) so
that the finest mesh stays affordable.

    .venv/bin/python benchmarks/elastic_convergence.py --h-min 0.1 0.05 0.025
"""
import argparse
import json
import time

import numpy as np
from mpi4py import MPI

from fem_gouge import compat, scenario
from fem_gouge.elastic import ElasticLayerProblem
from fem_gouge.runner import simulate

STRAINS = (0.16, 0.18, 0.2)


def tip(prob, gdot: float) -> float:
    """The tip position of the accepted state (collective)."""
    Q = prob.forms.Q
    n = compat.owned_nodes(Q)
    xy = compat.dof_coordinates(Q)[:n]
    g = compat.values(prob.output_fields()["gdot_pl"])[:n]
    on = np.abs(xy[:, 1]) < 1e-9
    x = xy[on & (g > gdot), 0]
    W = prob.scn.mesh.W
    local = float(x.max()) if x.size else -np.inf
    far = prob.comm.allreduce(local, op=MPI.MAX)
    return far - 0.5 * W if np.isfinite(far) else 0.0


def run(h_min: float, W: float, end: float) -> dict:
    scn = scenario.load("elastic-weak-spot").with_options(
        W=W, h_min=h_min, h_max=4 * h_min, end_strain=end, output_every=0,
        output_strains=STRAINS, profiles=())
    prob = ElasticLayerProblem(scn, comm=MPI.COMM_WORLD)
    g = scn.loading.gdot
    out = {"h_min": h_min, "cells": prob.stats()["cells"], "tip": {}, "band_width": {}}

    def on_step(p, row, info):
        for e in STRAINS:
            if info is not None and info.milestone is not None \
                    and abs(info.milestone * g - e) < 1e-9:
                out["tip"][e] = tip(p, g)
                out["band_width"][e] = row["band_width"]
    t = time.perf_counter()
    series, stepper = simulate(scn, prob, on_step=on_step)
    out.update(wall_s=time.perf_counter() - t, steps=stepper.state.steps,
               peak_stress=float(series["stress"].max()))
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--h-min", nargs="+", type=float, default=[0.1, 0.05, 0.025])
    parser.add_argument("--W", type=float, default=2.0)
    parser.add_argument("--end", type=float, default=max(STRAINS))
    args = parser.parse_args()
    for h in args.h_min:
        row = run(h, args.W, args.end)
        if MPI.COMM_WORLD.rank == 0:
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
