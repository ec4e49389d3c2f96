"""Many runs of one scenario with different options, in one process or spread over worker
processes (issue 14 item 1): the engine of `fem-gouge sensitivity` and a calibration's
"parameters -> series and profiles".

    from fem_gouge.batch import Batch
    batch = Batch("disorder-limited")                   # a base scenario, overrides=... optional
    r = batch.run({"kappa0": 0.05, "c0": 0.02})         # a BatchResult: series, profiles, error
    rs = batch.map([{"kappa0": 0.05}, {"R0": 0.02}], jobs=2)       # in order, in 2 processes
    vs = batch.map(sets, jobs=2, reduce=observables.compute)      # only what reduce returns

What is kept, per process: the mesh of each distinct [mesh] table (gmsh runs once) and the
compiled forms.  A batch builds its band problems with every parameter of
forms.RUNTIME_PARAMS as a dolfinx Constant, so one JIT compilation serves all their values;
another parameter the forms contain (e.g. p, rho_G, or kappa0 or D0 crossing 0, which change
what is built) is compiled in, and each new value of it compiles once, into the JIT cache; one
they do not contain (gdot, a0, the initial state, the solver options) costs nothing.  What is
built again for each run: the BandProblem on the kept mesh (the UFL, the solver's matrix and
SNES, the outputs) and the stepper, ~11 ms against ~110 ms of stepping for the default
disorder-limited band (median of 4 runs at a moment of low load; benchmarks/README.md, "Batch
throughput", has the profile): nothing of one run's state (kept Jacobian, scales,
energy, plastic strain) can leak into the next, so a run of a batch is the run `fem-gouge run`
does with the same options, bitwise (tests/test_batch.py).  No files, no plots.

A run that fails (SolverError) gives a BatchResult with series None and its error; options that
are not valid are refused (ParameterError naming the set) before anything runs.
"""
from __future__ import annotations

import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context

from . import mesh as mesh_mod
from .forms import RUNTIME_PARAMS
from .logs import quiet_jit_logs
from .params import ParameterError
from .runner import SolverError, resolve, simulate
from .scenario import Scenario
from .stepping import AdaptiveStepper
from .sweep import check_jobs


@dataclass
class BatchResult:
    """One run of a batch: its options (the set given to run), the resolved scenario, the
    series ({column: array}, as runner.simulate returns them; None if the run failed), the
    profiles at the scenario's profile strains ({strain: {"y": ..., field: ...}}, band and
    layer kinds), the accepted steps, the wall time of the run and the error ('' if none)."""
    options: dict
    scenario: Scenario
    series: dict | None
    profiles: dict = field(default_factory=dict)
    steps: int = 0
    wall_time_s: float = 0.0
    error: str = ""


class Batch:
    """Runs of the scenario `base` (a name, a TOML path or a Scenario; with `overrides`), each
    with its own options on top (see module).  comm: the ranks of each band run (default
    MPI.COMM_SELF: one process, one run)."""

    def __init__(self, base, overrides: dict | None = None, comm=None):
        self.base = resolve(base, dict(overrides or {}, plots=False))
        self._comm = comm
        self._meshes = {}

    @property
    def comm(self):
        if self._comm is None:
            from mpi4py import MPI
            self._comm = MPI.COMM_SELF
        return self._comm

    def scenario(self, options: dict) -> Scenario:
        """The base scenario with options applied (validated: ParameterError)."""
        return self.base.with_options(**options) if options else self.base

    def problem(self, scn: Scenario):
        """The problem of scn on this batch's kept mesh for its [mesh] table."""
        if scn.dim == 0:
            from .point import PointProblem
            return PointProblem(scn)
        if scn.kind not in ("band", "layer"):
            raise ParameterError(f"{scn.name}: a batch runs homogeneous, band and layer "
                                 f"scenarios, not kind {scn.kind!r}")
        from .band import BandProblem
        key = (scn.dim, repr(scn.mesh))
        mesh = self._meshes.get(key)
        if mesh is None:
            mesh = self._meshes[key] = mesh_mod.from_options(self.comm, scn.mesh,
                                                             layer=scn.dim == 2)
        return BandProblem(scn, comm=self.comm, mesh=mesh, runtime=RUNTIME_PARAMS)

    def run(self, options: dict | None = None) -> BatchResult:
        """One run of the base scenario with options (see BatchResult)."""
        options = dict(options or {})
        scn = self.scenario(options)
        t0 = time.perf_counter()
        problem = self.problem(scn)
        stepper = AdaptiveStepper(problem, scn.stepper_options())
        profiles = {}
        g = scn.loading.gdot

        def on_step(problem, row, info):
            if info is None or info.milestone is None:
                return
            for s in scn.output.profiles:
                if math.isclose(s, info.milestone * g, rel_tol=1e-9):
                    profiles[s] = {k: v.copy() for k, v in problem.profile().items()}

        try:
            series, _ = simulate(scn, problem, stepper,
                                 on_step=on_step if hasattr(problem, "profile") else None)
        except SolverError as exc:
            return BatchResult(options, scn, None, profiles, stepper.state.steps,
                               time.perf_counter() - t0, str(exc))
        return BatchResult(options, scn, series, profiles, stepper.state.steps,
                           time.perf_counter() - t0)

    def map(self, option_sets, jobs: int = 1, reduce=None, log=None) -> list:
        """run(options) for each set, in order: BatchResults, or reduce(result) for each if
        reduce is given (a module-level function when jobs > 1: it runs in the workers, so
        that only its value comes back).  jobs: worker processes (1: this process).  log(i, n):
        called as results arrive."""
        option_sets = [dict(o) for o in option_sets]
        jobs = check_jobs(jobs)
        for i, options in enumerate(option_sets):
            try:
                self.scenario(options)
            except ParameterError as exc:
                raise ParameterError(f"option set {i} ({options}): {exc}") from None
        reduce = reduce or _identity
        n = len(option_sets)
        if jobs == 1 or n <= 1:
            out = []
            for options in option_sets:
                out.append(reduce(self.run(options)))
                if log is not None:
                    log(len(out), n)
            return out
        workers = min(jobs, n)
        size = max(1, n // (8 * workers))       # chunks: a few per worker and progress to show
        chunks = [option_sets[i:i + size] for i in range(0, n, size)]
        out, done = [], 0
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                                 initializer=_start_worker,
                                 initargs=(self.base,)) as pool:
            for values in pool.map(_run_chunk, chunks, [reduce] * len(chunks)):
                out.extend(values)
                done += len(values)
                if log is not None:
                    log(done, n)
        return out


def _identity(result):
    return result


_WORKER: Batch | None = None


def _start_worker(base: Scenario):
    """A worker process's Batch, its runs serial (MPI.COMM_SELF)."""
    global _WORKER
    quiet_jit_logs(False)
    _WORKER = Batch(base)


def _run_chunk(option_sets: list, reduce) -> list:
    return [reduce(_WORKER.run(options)) for options in option_sets]
