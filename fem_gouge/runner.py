"""Run a scenario: build its problem, step it to the end strain, write its outputs.

    scenario -> problem (point.PointProblem or band.BandProblem) -> stepping.AdaptiveStepper
             -> series.csv, summary.json, profiles/, fields.xdmf, PNG plots, checkpoint/

`simulate` does the stepping and hands each accepted step to callbacks; `run` adds the files;
`resume` continues an interrupted run from its checkpoint, appending to the same files.

Where files go: a run writes into a staging directory `.<DIR>.partial` beside DIR and renames
it to DIR when it ends.  A run that completes has summary status "complete".  One interrupted
by Ctrl-C or SIGTERM stops at the end of the batch of steps it is in (BandProblem.series_batch,
at most 64), closes its files, writes a checkpoint
and becomes DIR with status "interrupted" (`fem-gouge resume DIR` continues it).  One that
fails (bad input, a solver that cannot go on) leaves nothing.
"""
from __future__ import annotations

import math
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import checkpoint, output, scenario as scenario_mod
from .params import ParameterError
from .progress import Progress
from .scenario import Scenario
from .stepping import AdaptiveStepper, StepperOptions, StepSizeError


class SolverError(RuntimeError):
    """The time integration could not continue; the message says where and why."""


class RunInterrupted(Exception):
    """The run was stopped by a signal; its outputs and checkpoint are in `out`."""

    def __init__(self, out: Path | None, strain: float):
        self.out, self.strain = out, strain
        where = f"; resume with: fem-gouge resume {out}" if out is not None else ""
        super().__init__(f"interrupted at strain {strain:.6g}{where}")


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
                          dt_max=sol.dt_max_strain / g, dt_min=sol.dt_min, fixed=sol.fixed_dt,
                          newton_rtol=sol.newton_rtol, newton_max_it=sol.newton_max_it)


def milestone_strains(scn: Scenario) -> list[float]:
    """Strains the steps must land on (profiles, field output); those past the end are not
    reached, so a shorter run of a scenario keeps its other settings."""
    strains = set(scn.output.profiles) | set(scn.output.output_strains)
    return sorted(s for s in strains if s <= scn.loading.end_strain)


def series_columns(problem) -> tuple:
    return ("time", "strain") + tuple(problem.series_columns) + ("dt", "newton_its")


def simulate(scn: Scenario, problem=None, stepper=None, on_step=None,
             progress: Progress | None = None, needs_state=None):
    """Step `scn` to its end strain.  on_step(problem, row, info) is called for the initial
    state (info None, unless the stepper continues a run) and for every accepted step, in
    order; row holds time, strain, the problem's columns, dt, newton_its.  The rows come in
    batches of up to problem.series_batch steps (the problem computes their outputs together),
    so when on_step sees a row the problem may already be further on: it is at that row's
    state only for the last row of a batch (info.step == stepper.state.steps), which
    needs_state(info) -> True forces for a step (and every milestone step is).
    Returns (series, stepper), series holding the rows of this call as numpy arrays."""
    problem = problem or build_problem(scn)
    stepper = stepper or AdaptiveStepper(problem, stepper_options(scn))
    g = scn.loading.gdot
    columns = series_columns(problem)
    series = {c: [] for c in columns}      # per column, one array per batch of rows
    pending = []              # the StepInfo of accepted steps whose rows are not out yet

    def emit(batch: dict, infos: list):
        for c in columns:
            series[c].append(batch[c])
        if on_step is None and progress is None:
            return
        values = {c: batch[c].tolist() for c in columns}
        rows = [{c: values[c][i] for c in columns} for i in range(len(infos))]
        if on_step is not None:
            for row, info in zip(rows, infos):
                on_step(problem, row, info)
        if progress is not None:
            progress.update(rows[-1])

    def flush():
        if not pending:
            return
        batch = problem.take_series()
        batch.update(time=np.array([i.t for i in pending]), dt=np.array([i.dt for i in pending]),
                     newton_its=np.array([i.newton_its for i in pending]))
        batch["strain"] = batch["time"] * g
        infos = list(pending)
        pending.clear()
        emit(batch, infos)

    def on_accepted(info):
        pending.append(info)
        if len(pending) >= problem.series_batch or info.milestone is not None \
                or (needs_state is not None and needs_state(info)):
            flush()

    if stepper.state.steps == 0:
        t = stepper.state.t
        emit({c: np.array([v]) for c, v in dict(time=t, strain=t * g, dt=0.0, newton_its=0,
                                                **problem.series_row()).items()}, [None])
    try:
        stepper.run(scn.loading.end_strain / g,
                    milestones=[s / g for s in milestone_strains(scn)],
                    on_step=on_accepted)
        flush()
    except StepSizeError as exc:
        flush()               # the rows up to the failure
        raise SolverError(f"{scn.name}: time integration failed at strain "
                          f"{stepper.state.t * g:.6g}: {exc}") from None
    finally:
        if progress is not None:
            progress.close()
    return {c: np.concatenate(v) if v else np.empty(0) for c, v in series.items()}, stepper


def run(scn, out=None, overrides=None, force=False, quiet=False, comm=None) -> RunResult:
    """Run a scenario and write DIR/series.csv, DIR/summary.json, plots (and, for band and layer
    scenarios, DIR/fields.xdmf and DIR/profiles/).  out=None runs without writing files."""
    scn = resolve(scn, overrides)
    comm = _default_comm(scn, comm)
    rank = comm.rank if comm is not None else 0
    out = Path(out) if out is not None else None
    if out is not None and rank == 0:
        output.check_output_dir(out, force)
    problem = build_problem(scn, comm)
    stepper = AdaptiveStepper(problem, stepper_options(scn))
    stage = None
    if out is not None:
        stage = output.open_staging(out) if rank == 0 else None
        stage = comm.bcast(stage, root=0) if comm is not None else stage
    return _execute(scn, problem, stepper, out, stage, comm, quiet, prior=None)


def resume(directory, quiet=False, comm=None) -> RunResult:
    """Continue an interrupted run in DIR (or its staging directory, after a hard kill) from its
    checkpoint; appends to series.csv and fields.xdmf and ends as `run` does."""
    directory = Path(directory)
    out = directory
    if directory.name.startswith(".") and directory.name.endswith(".partial"):
        out = directory.with_name(directory.name[1:-len(".partial")])
    ckpt = directory / "checkpoint"
    try:
        meta = checkpoint.read_meta(ckpt)
    except FileNotFoundError:
        raise ParameterError(f"no checkpoint in {directory}: only runs interrupted by a signal, "
                             "or run with --checkpoint-every N, can be resumed") from None
    scn = scenario_mod.from_options(meta["scenario"])
    comm = _default_comm(scn, comm)
    rank = comm.rank if comm is not None else 0
    problem = build_problem(scn, comm)
    stepper = AdaptiveStepper(problem, stepper_options(scn))
    checkpoint.restore(ckpt, comm, stepper, problem)
    stage = output.staging_dir(out)
    if rank == 0:
        if directory != stage:
            if stage.exists():
                raise ParameterError(f"{stage} exists: another run of {out} is going on or was "
                                     "killed; resume that one or remove it")
            directory.rename(stage)
        output.truncate_series(stage / "series.csv", meta["series_rows"])
        if (stage / "fields.xdmf").exists():
            from .band import truncate_xdmf
            truncate_xdmf(stage / "fields.xdmf", meta["t"])
    if comm is not None:
        comm.barrier()
    return _execute(scn, problem, stepper, out, stage, comm, quiet, prior=meta)


def _default_comm(scn: Scenario, comm):
    if scn.kind != "homogeneous" and comm is None:
        from mpi4py import MPI
        return MPI.COMM_WORLD
    return comm


def _execute(scn, problem, stepper, out, stage, comm, quiet, prior) -> RunResult:
    """Step to the end, writing into stage; finish, or on a signal stop cleanly (see module)."""
    rank = comm.rank if comm is not None else 0
    writers, on_step, needs_state = [], None, None
    stop = _StopOnSignal(comm)
    if stage is not None:
        on_step, writers, needs_state = _file_callbacks(scn, problem, stepper, stage, rank,
                                                        comm, prior)
    t_wall = time.perf_counter()

    def on_step_and_signals(problem, row, info):
        if on_step is not None:
            on_step(problem, row, info)
        # at the end of a batch only: the problem's state is then this row's (a checkpoint)
        if info is not None and info.step == stepper.state.steps and stop.requested():
            raise _Stop

    status, series = "complete", None
    try:
        with stop:
            series, _ = simulate(scn, problem, stepper, on_step=on_step_and_signals,
                                 progress=Progress(scn, quiet=quiet or rank != 0),
                                 needs_state=needs_state)
    except _Stop:
        status = "interrupted"
    except BaseException:
        for w in writers:
            w.close()
        if stage is not None and rank == 0:
            if prior is None:
                output.discard_staging(stage)
            else:   # keep the outputs and checkpoint that the resumed run started from
                output.finish_staging(stage, out)
        raise
    for w in writers:
        w.close()
    wall = time.perf_counter() - t_wall + (prior or {}).get("wall_time_s", 0.0)
    if stage is None:
        if status == "interrupted":
            raise RunInterrupted(None, stepper.state.t * scn.loading.gdot)
        return RunResult(scenario=scn, series=series, summary=_summary(scn, problem, stepper,
                                                                       series, wall, status),
                         out=None)
    if status == "interrupted":
        _save_checkpoint(scn, problem, stepper, stage, comm, wall)
    elif rank == 0:
        output.discard_staging(stage / "checkpoint")    # a finished run needs none
    # the rows of an interrupted run, or of a resumed run before its restart, are only in
    # series.csv (which rank 0 writes)
    from_file = rank == 0 and (prior is not None or series is None)
    full = output.read_series(stage / "series.csv") if from_file else series
    summary = _summary(scn, problem, stepper, full, wall, status) if full is not None else None
    if rank == 0:
        output.write_json(stage / "summary.json", summary)
        if scn.output.plots and status == "complete":
            from . import plots
            plots.plot_run(scn, full, stage, companions=_companions(scn))
        output.finish_staging(stage, out)
    if comm is not None:
        comm.barrier()
    if status == "interrupted":
        raise RunInterrupted(out, stepper.state.t * scn.loading.gdot)
    return RunResult(scenario=scn, series=full, summary=summary, out=out)


def _save_checkpoint(scn, problem, stepper, stage, comm, wall):
    rows = stepper.state.steps + 1       # series.csv rows: the initial state and every step
    checkpoint.save(stage / "checkpoint", comm, stepper, problem,
                    {"scenario": scenario_mod.to_options(scn), "series_rows": rows,
                     "wall_time_s": wall})


def _companions(scn: Scenario) -> dict:
    """Cheap comparison curves for the plots: a homogeneous run with breakage is drawn beside
    the same run without breakage (Fig. 2)."""
    if scn.kind != "homogeneous" or scn.params.kappa0 == 0.0:
        return {}
    series, _ = simulate(scn.with_options(kappa0=0.0))
    return {f"{scn.name} (no breakage)": series}


def _file_callbacks(scn, problem, stepper, stage: Path, rank: int, comm, prior):
    """Callbacks writing series.csv, profiles, fields and checkpoints during the run:
    (on_step, writers, needs_state), needs_state(info) saying which steps write the problem's
    state (fields, checkpoints; profiles are at milestones)."""
    writers = []
    series_writer = None
    if rank == 0:
        series_writer = output.SeriesWriter(stage / "series.csv", series_columns(problem),
                                            append=prior is not None)
        writers.append(series_writer)
    field_writer = None
    if hasattr(problem, "field_writer"):
        field_writer = problem.field_writer(stage / "fields.xdmf")
        writers.append(field_writer)
    g = scn.loading.gdot
    every_output = scn.output.output_every if field_writer is not None else 0
    every_checkpoint = scn.output.checkpoint_every
    t_wall = time.perf_counter()

    def matches(strains, milestone):
        return milestone is not None and any(math.isclose(s, milestone, rel_tol=1e-9)
                                             for s in strains)

    def needs_state(info):
        return bool((every_output and info.step % every_output == 0)
                    or (every_checkpoint and info.step % every_checkpoint == 0))

    def on_step(problem, row, info):
        steps = info.step if info is not None else stepper.state.steps
        if series_writer is not None:
            series_writer.write(row, flush=info is None or steps == stepper.state.steps)
        milestone = info.milestone * g if info and info.milestone is not None else None
        for s in scn.output.profiles:
            if matches([s], milestone):
                prof = problem.profile()
                if rank == 0:
                    output.write_profile(stage / "profiles", s, prof)
        if field_writer is not None:
            if info is None or matches(scn.output.output_strains, milestone) \
                    or (every_output and steps % every_output == 0) \
                    or math.isclose(row["strain"], scn.loading.end_strain, rel_tol=1e-12):
                field_writer.write(row["time"])
        if every_checkpoint and info is not None and steps % every_checkpoint == 0:
            if series_writer is not None:
                series_writer.flush()
            if hasattr(field_writer, "sync"):
                field_writer.sync()
            wall = time.perf_counter() - t_wall + (prior or {}).get("wall_time_s", 0.0)
            _save_checkpoint(scn, problem, stepper, stage, comm, wall)

    return on_step, writers, needs_state


def _summary(scn, problem, stepper, series, wall, status) -> dict:
    st = stepper.state
    columns = list(series)
    return {
        "scenario": scn.name, "kind": scn.kind, "description": scn.description,
        "status": status,
        "options": scn.options(),
        "columns": {c: output.UNITS.get(c, "?") for c in columns},
        "solver": {"integrator": stepper.options.method, "steps": st.steps,
                   "rejected_steps": st.rejected, "newton_failures": st.newton_failures,
                   "newton_iterations": st.newton_its, "wall_time_s": wall, **problem.stats()},
        "final": {c: float(series[c][-1]) for c in columns},
        "versions": output.versions(),
    }


class _Stop(Exception):
    """Raised between two steps when a stop was requested by a signal."""


class _StopOnSignal:
    """SIGINT and SIGTERM ask the run to stop at the end of its batch of steps (agreed on by all
    ranks); a second signal stops at once."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, comm):
        self.comm = comm
        self._flag = False
        self._old = {}

    def _handler(self, signum, frame):
        if self._flag:
            raise KeyboardInterrupt
        self._flag = True

    def requested(self) -> bool:
        if self.comm is not None and self.comm.size > 1:
            return bool(self.comm.allreduce(int(self._flag)))
        return self._flag

    def __enter__(self):
        for sig in self.SIGNALS:
            try:
                self._old[sig] = signal.signal(sig, self._handler)
            except ValueError:       # not the main thread: no signal handling
                pass
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False
