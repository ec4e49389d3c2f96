"""Run a scenario: build its problem, step it to the end strain, write its outputs.

    scenario -> problem (point.PointProblem or band.BandProblem) -> stepping.AdaptiveStepper
             -> series.csv, summary.json, profiles/, fields.xdmf, PNG plots

`simulate` does the stepping and hands each accepted step to callbacks; `run` adds the files.
"""
from __future__ import annotations

import math
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import output, scenario as scenario_mod
from .params import ParameterError
from .progress import Progress
from .scenario import Scenario
from .stepping import AdaptiveStepper, StepperOptions, StepSizeError


class SolverError(RuntimeError):
    """The time integration could not continue; the message says where and why."""


@dataclass
class RunResult:
    scenario: Scenario
    series: dict            # column -> numpy array, one entry per accepted step (and t = 0)
    summary: dict
    out: Path | None = None


def resolve(scn, overrides: dict | None = None) -> Scenario:
    """A Scenario from a name, a TOML path or a Scenario, with overrides applied (validated)."""
    if not isinstance(scn, Scenario):
        scn = scenario_mod.load(scn)
    return scn.with_options(**overrides) if overrides else scn


def build_problem(scn: Scenario, comm=None):
    if scn.kind == "homogeneous":
        from .point import PointProblem
        return PointProblem(scn)
    from mpi4py import MPI
    from .band import BandProblem
    return BandProblem(scn, comm=comm or MPI.COMM_WORLD)


def stepper_options(scn: Scenario) -> StepperOptions:
    g, sol = scn.loading.gdot, scn.solver
    return StepperOptions(method=sol.integrator, rtol=sol.rtol, dt_initial=sol.dt_initial_strain / g,
                          dt_max=sol.dt_max_strain / g, dt_min=sol.dt_min, fixed=sol.fixed_dt)


def milestone_strains(scn: Scenario) -> list[float]:
    strains = set(scn.output.profiles) | set(scn.output.output_strains)
    for s in strains:
        if not 0.0 < s <= scn.loading.end_strain:
            raise ParameterError(f"output strain {s:g} is outside (0, end_strain = "
                                 f"{scn.loading.end_strain:g}]")
    return sorted(strains)


def simulate(scn: Scenario, problem=None, on_step=None, progress: Progress | None = None):
    """Step `scn` to its end strain.  on_step(problem, row, info) is called at t = 0 (info None)
    and after every accepted step; row holds time, strain, the problem's columns, dt, newton_its.
    Returns (series dict of arrays, stepper)."""
    problem = problem or build_problem(scn)
    g = scn.loading.gdot
    stepper = AdaptiveStepper(problem, stepper_options(scn))
    columns = ("time", "strain") + tuple(problem.series_columns) + ("dt", "newton_its")
    series = {c: [] for c in columns}

    def record(info):
        row = dict(time=stepper.state.t, strain=stepper.state.t * g, **problem.series_row(),
                   dt=info.dt if info else 0.0, newton_its=info.newton_its if info else 0)
        for c in columns:
            series[c].append(row[c])
        if on_step is not None:
            on_step(problem, row, info)
        if progress is not None:
            progress.update(row)

    record(None)
    try:
        stepper.run(scn.loading.end_strain / g,
                    milestones=[s / g for s in milestone_strains(scn)],
                    on_step=record)
    except StepSizeError as exc:
        raise SolverError(f"{scn.name}: time integration failed at strain "
                          f"{stepper.state.t * g:.6g}: {exc}") from None
    finally:
        if progress is not None:
            progress.close()
    return {c: np.asarray(v) for c, v in series.items()}, stepper


def run(scn, out=None, overrides=None, force=False, quiet=False, comm=None) -> RunResult:
    """Run a scenario and write DIR/series.csv, DIR/summary.json, plots (and, for band and layer
    scenarios, DIR/fields.xdmf and DIR/profiles/).  out=None runs without writing files."""
    scn = resolve(scn, overrides)
    milestone_strains(scn)
    if scn.kind != "homogeneous" and comm is None:
        from mpi4py import MPI
        comm = MPI.COMM_WORLD
    rank = comm.rank if comm is not None else 0
    out = Path(out) if out is not None else None
    if out is not None and rank == 0:
        output.check_output_dir(out, force)
    problem = build_problem(scn, comm)
    stage = None
    writers = []
    if out is not None:
        stage = output.open_staging(out) if rank == 0 else None
        if comm is not None:
            stage = comm.bcast(stage, root=0)
    t_wall = time.perf_counter()
    try:
        on_step = None
        if stage is not None:
            on_step, writers = _file_callbacks(scn, problem, stage, rank)
        with _terminate_as_interrupt():
            series, stepper = simulate(scn, problem, on_step=on_step,
                                       progress=Progress(scn, quiet=quiet or rank != 0))
        for w in writers:
            w.close()
    except BaseException:
        for w in writers:
            w.close()
        if stage is not None and rank == 0:
            output.discard_staging(stage)
        raise
    wall = time.perf_counter() - t_wall
    summary = _summary(scn, problem, stepper, series, wall)
    if stage is not None:
        if rank == 0:
            output.write_json(stage / "summary.json", summary)
            if scn.output.plots:
                from . import plots
                plots.plot_run(scn, series, stage, companions=_companions(scn))
            output.finish_staging(stage, out)
        if comm is not None:
            comm.barrier()
    return RunResult(scenario=scn, series=series, summary=summary, out=out)


def _companions(scn: Scenario) -> dict:
    """Cheap comparison curves for the plots: a homogeneous run with breakage is drawn beside
    the same run without breakage (Fig. 2)."""
    if scn.kind != "homogeneous" or scn.params.kappa0 == 0.0:
        return {}
    series, _ = simulate(scn.with_options(kappa0=0.0))
    return {f"{scn.name} (no breakage)": series}


def _file_callbacks(scn, problem, stage: Path, rank: int):
    """Callbacks writing series.csv, profiles and fields during the run."""
    columns = ("time", "strain") + tuple(problem.series_columns) + ("dt", "newton_its")
    writers = []
    series_writer = output.SeriesWriter(stage / "series.csv", columns) if rank == 0 else None
    if series_writer is not None:
        writers.append(series_writer)
    field_writer = None
    if hasattr(problem, "field_writer"):
        field_writer = problem.field_writer(stage / "fields.xdmf")
        writers.append(field_writer)
    profile_strains = set(scn.output.profiles)
    field_strains = set(scn.output.output_strains)
    g = scn.loading.gdot
    counter = {"steps": 0}

    def on_step(problem, row, info):
        if series_writer is not None:
            series_writer.write(row)
        milestone = info.milestone * g if info and info.milestone is not None else None
        hit = next((s for s in profile_strains if milestone is not None
                    and math.isclose(s, milestone, rel_tol=1e-9)), None)
        if hit is not None:
            prof = problem.profile()
            if rank == 0:
                output.write_profile(stage / "profiles", hit, prof)
        if field_writer is not None:
            every = scn.output.output_every
            at_strain = milestone is not None and any(math.isclose(s, milestone, rel_tol=1e-9)
                                                      for s in field_strains)
            if info is None or at_strain or (every and counter["steps"] % every == 0) \
                    or math.isclose(row["strain"], scn.loading.end_strain, rel_tol=1e-12):
                field_writer.write(row["time"])
        counter["steps"] += 1

    return on_step, writers


def _summary(scn, problem, stepper, series, wall) -> dict:
    st = stepper.state
    columns = list(series)
    return {
        "scenario": scn.name, "kind": scn.kind, "description": scn.description,
        "status": "complete",
        "options": scn.options(),
        "columns": {c: output.UNITS.get(c, "?") for c in columns},
        "solver": {"integrator": stepper.options.method, "steps": st.steps,
                   "rejected_steps": st.rejected, "newton_failures": st.newton_failures,
                   "newton_iterations": st.newton_its, "wall_time_s": wall, **problem.stats()},
        "final": {c: float(series[c][-1]) for c in columns},
        "versions": output.versions(),
    }


class _terminate_as_interrupt:
    """Treat SIGTERM like Ctrl-C, so that the files are closed the same way."""

    def __enter__(self):
        self._old = None
        if sys.platform != "win32":
            try:
                self._old = signal.signal(signal.SIGTERM, self._raise)
            except ValueError:   # not the main thread
                self._old = None
        return self

    @staticmethod
    def _raise(signum, frame):
        raise KeyboardInterrupt

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)
        return False
