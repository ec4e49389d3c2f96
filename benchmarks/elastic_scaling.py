"""The elastic layer's linear solvers (kind 'elastic-layer'): cost per step against the number of
cells, and Krylov iterations through the weak-spot scene.

Cost per step (default): structured triangles of [0, 0.5] x [-1, 1] (uniform, the cells given)
with a band across the layer: the x-invariant extension of the disorder-limited 1-D band at
strain 0.19, past the peak (fem_gouge.verification.elastic_states.banded_state), then STEPS
backward Euler steps of strain 1e-3; per step: wall time (median and min), Newton iterations
and Krylov iterations per Newton iteration.

    .venv/bin/python benchmarks/elastic_scaling.py --cells 1e4 1e5 1e6 --solvers krylov lu
    mpirun -n 2 .venv/bin/python benchmarks/elastic_scaling.py --cells 1e5

--scene: the weak-spot scene on W = 2 L (elastic-weak-spot with h_min 0.05, h_max 0.2,
rtol 1e-4), stepped adaptively to strain 0.2 with each solver; Newton and Krylov iterations per
phase: loading before the flow (strain < 0.15), onset (to the nucleation at 0.156), the tip
running (to 0.1724, when it reaches the end) and the band spanning the layer.  'amg' is the
solver before the field split (BoomerAMG on the whole mixed matrix: the layout without its
elliptic block), stopped after --budget seconds.

    .venv/bin/python benchmarks/elastic_scaling.py --scene --solvers krylov lu amg

Every line printed is one JSON record (with the 1-minute load average at its end: the machine
is shared).
"""
import argparse
import contextlib
import dataclasses
import json
import math
import os
import time

import numpy as np
from mpi4py import MPI

from fem_gouge import forms, scenario
from fem_gouge.band import BandProblem
from fem_gouge.elastic import ElasticLayerProblem
from fem_gouge.runner import simulate
from fem_gouge.stepping import AdaptiveStepper, NewtonTest, StepSizeError
from fem_gouge.verification.elastic_states import banded_state

STEPS = 5
W, L = 0.5, 1.0
BAND_STRAIN, STEP_STRAIN = 0.19, 1e-3
PHASES = (("loading", 0.15), ("onset", 0.156), ("tip running", 0.1724), ("band spans", 0.2))


class _OverBudget(Exception):
    pass


@contextlib.contextmanager
def _whole_matrix_amg():
    """Problems built inside get the elastic forms' layout without its elliptic block, so
    their 'krylov' solver is BoomerAMG on the whole matrix (the solver before the split)."""
    layout = forms.ElasticForms.row_layout
    forms.ElasticForms.row_layout = lambda self: dataclasses.replace(layout(self),
                                                                      elliptic=None)
    try:
        yield
    finally:
        forms.ElasticForms.row_layout = layout


def band_profile():
    """The 1-D disorder-limited band at BAND_STRAIN: (its scenario, profile, stress)."""
    scn = scenario.load("disorder-limited").with_options(h_min=1e-2, h_max=5e-2,
                                                         end_strain=BAND_STRAIN)
    band = BandProblem(scn, comm=MPI.COMM_SELF)
    simulate(scn, band)
    return scn, band.profile(), band.stress


def case(cells: float, solver: str, band, steps: int = STEPS) -> dict:
    comm = MPI.COMM_WORLD
    ny = max(2, int(round(math.sqrt(cells / 2 * 2 * L / W))))
    nx = max(1, int(round(cells / 2 / ny)))
    base, profile, stress = band
    scn = dataclasses.replace(base, kind="elastic-layer").with_options(
        W=W, L=L, nx=nx, h_min=2 * L / ny, h_max=2 * L / ny, fine_width=0.5 * L,
        linear_solver=solver, rtol=1e-4)
    t0 = time.perf_counter()
    prob = ElasticLayerProblem(scn, comm=comm)
    setup = time.perf_counter() - t0
    prob.set_state(banded_state(prob, profile, stress))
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

    rows = [step(STEP_STRAIN / g) for _ in range(steps)]
    walls = np.array([r[0] for r in rows])
    its = sum(r[1] for r in rows)
    return dict(cells=prob.stats()["cells"], dofs=prob.stats()["dofs"], solver=solver,
                ranks=comm.size, s_per_step=[round(float(w), 4) for w in walls],
                s_per_step_median=float(np.median(walls)),
                s_per_step_min=float(walls.min()), newton_per_step=its / steps,
                krylov_per_newton=sum(r[2] for r in rows) / its if solver == "krylov" else 1.0,
                setup_s=setup, stress=prob.stress, load_avg=os.getloadavg()[0])


def scene(solver: str, budget: float) -> dict:
    """The weak-spot scene (W = 2 L, coarse) to strain 0.2 with `solver` ('amg': the whole-
    matrix BoomerAMG): per phase accepted steps, Newton and Krylov iterations, wall time."""
    scn = scenario.load("elastic-weak-spot").with_options(
        W=2.0, h_min=0.05, h_max=0.2, rtol=1e-4,
        linear_solver="lu" if solver == "lu" else "krylov")
    with _whole_matrix_amg() if solver == "amg" else contextlib.nullcontext():
        prob = ElasticLayerProblem(scn, comm=MPI.COMM_WORLD)
    sol, g = prob.solver, scn.loading.gdot
    stepper = AdaptiveStepper(prob, scn.stepper_options())
    phases = {name: dict(steps=0, newton=0, krylov=0, wall=0.0) for name, _ in PHASES}
    last = dict(t=time.perf_counter(), its=0, lin=0)
    start = last["t"]

    def on_step(info):
        e = info.t * g
        name = next(n for n, end in PHASES if e <= end + 1e-12)
        now = time.perf_counter()
        p = phases[name]
        p["steps"] += 1
        p["newton"] += sol.total_its - last["its"]
        p["krylov"] += sol.total_linear - last["lin"]
        p["wall"] += now - last["t"]
        last.update(t=now, its=sol.total_its, lin=sol.total_linear)
        if now - start > budget:
            raise _OverBudget(e)

    reached, status = PHASES[-1][1], "complete"
    try:
        stepper.run(PHASES[-1][1] / g, milestones=[end / g for _, end in PHASES],
                    on_step=on_step)
    except _OverBudget as exc:
        reached, status = float(exc.args[0]), f"stopped after {budget:g} s"
    except StepSizeError as exc:       # a solver that gives up is a result here
        reached, status = stepper.state.t * g, f"failed: {exc}"
    for p in phases.values():
        p["krylov_per_newton"] = (p["krylov"] / p["newton"] if p["newton"] and solver != "lu"
                                  else None)
        p["s_per_step"] = p["wall"] / p["steps"] if p["steps"] else None
    return dict(scene="elastic-weak-spot W=2 coarse", solver=solver, cells=prob.stats()["cells"],
                status=status, strain_reached=reached, wall_s=time.perf_counter() - start,
                phases=phases, load_avg=os.getloadavg()[0])


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--cells", nargs="+", type=float, default=[1e4, 1e5])
    parser.add_argument("--solvers", nargs="+", default=["krylov", "lu"])
    parser.add_argument("--steps", type=int, default=STEPS, help="steps per case")
    parser.add_argument("--scene", action="store_true", help="the weak-spot scene, per phase")
    parser.add_argument("--budget", type=float, default=300.0,
                        help="--scene: stop a solver's run after this many seconds")
    args = parser.parse_args()
    rank0 = MPI.COMM_WORLD.rank == 0
    if args.scene:
        for solver in args.solvers:
            row = scene(solver, args.budget)
            if rank0:
                print(json.dumps(row), flush=True)
        return
    band = band_profile()
    for cells in args.cells:
        for solver in args.solvers:
            row = case(cells, solver, band, args.steps)
            if rank0:
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
