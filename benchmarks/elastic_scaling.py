"""Cost per step of the elastic layer (kind 'elastic-layer') against the number of cells, with
the Krylov solver (FGMRES + BoomerAMG on the monolithic matrix) and LU, on 1 or 2 ranks.

Each case: structured triangles of [0, 0.5] x [-1, 1] (uniform, the cells given), the
disorder-limited gouge with a cosine perturbation along x; one backward Euler step through the
elastic phase to strain 0.136 (just below yield), then STEPS backward Euler steps of strain
2.5e-4 in which plastic flow starts; per step: wall time (median and min), Newton iterations and
Krylov iterations per Newton iteration.

    .venv/bin/python benchmarks/elastic_scaling.py --cells 1e3 1e4 1e5
    mpirun -n 2 .venv/bin/python benchmarks/elastic_scaling.py --cells 1e5
"""
import argparse
import dataclasses
import json
import math
import os
import time

import numpy as np
from mpi4py import MPI

from fem_gouge import scenario
from fem_gouge.elastic import ElasticLayerProblem
from fem_gouge.stepping import NewtonTest

STEPS = 5
W, L = 0.5, 1.0


def case(cells: float, solver: str) -> dict:
    comm = MPI.COMM_WORLD
    ny = max(2, int(round(math.sqrt(cells / 2 * 2 * L / W))))
    nx = max(1, int(round(cells / 2 / ny)))
    base = scenario.load("layer-2d").with_options(linear_solver=solver, rtol=1e-4)
    scn = dataclasses.replace(base, kind="elastic-layer").with_options(
        W=W, L=L, nx=nx, h_min=2 * L / ny, h_max=2 * L / ny, fine_width=0.5 * L)
    t0 = time.perf_counter()
    prob = ElasticLayerProblem(scn, comm=comm)
    setup = time.perf_counter() - t0
    g = scn.loading.gdot
    sol = prob.solver
    blocks = prob.error_blocks()

    def step(h):
        u = prob.state()
        scale = 1e-6 * prob.magnitude(u)

        def norm(dy):
            local = max(float(np.abs(dy[b] / scale[b]).max(initial=0.0)) for b in blocks)
            return comm.allreduce(local, op=MPI.MAX)
        lin0, t = sol.total_linear, time.perf_counter()
        ok, its, reason = prob.try_step(0.0, h, newton=NewtonTest(norm, 1.0, 30, patient=True),
                                        jacobian="every")
        wall = time.perf_counter() - t
        if not ok:
            raise RuntimeError(reason)
        prob.accept(h)
        return wall, its, sol.total_linear - lin0

    step(0.136 / g)
    rows = [step(2.5e-4 / g) for _ in range(STEPS)]
    walls = np.array([r[0] for r in rows])
    its = sum(r[1] for r in rows)
    return dict(cells=prob.stats()["cells"], dofs=prob.stats()["dofs"], solver=solver,
                ranks=comm.size, s_per_step_median=float(np.median(walls)),
                s_per_step_min=float(walls.min()), newton_per_step=its / STEPS,
                krylov_per_newton=sum(r[2] for r in rows) / its if solver == "krylov" else 1.0,
                setup_s=setup, stress=prob.stress, load_avg=os.getloadavg()[0])


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--cells", nargs="+", type=float, default=[1e3, 1e4, 1e5])
    parser.add_argument("--solvers", nargs="+", default=["krylov", "lu"])
    args = parser.parse_args()
    for cells in args.cells:
        for solver in args.solvers:
            row = case(cells, solver)
            if MPI.COMM_WORLD.rank == 0:
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
