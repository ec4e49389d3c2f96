"""Run a scenario: build its problem, step it to the end strain, write its outputs.

    scenario -> problem (point.PointProblem or band.BandProblem) -> stepping.AdaptiveStepper
             -> series.csv, summary.json, profiles/, fields.xdmf, PNG plots, checkpoint/

`simulate` does the stepping and hands each accepted step to callbacks; `run` adds the files;
`resume` continues an interrupted run from its checkpoint, appending to the same files.

Where files go (fem_gouge.output): a run claims DIR (an OS lock beside it for the whole run),
writes into a staging directory `.<DIR>.partial` and renames it to DIR when it ends.  A run that
completes has summary status "complete".  One interrupted by Ctrl-C or SIGTERM (fem_gouge.signals)
stops before its first step or at the end of the batch of steps it is in
(BandProblem.series_batch, at most 64), closes its files, writes a checkpoint and becomes DIR
with status "interrupted" (`fem-gouge resume DIR` continues it, on any number of ranks); a signal
after the last step lets the results be written first.  One that fails (bad input, a solver that
cannot go on) leaves nothing, except a checkpoint it can be resumed from.
"""
from __future__ import annotations

import json
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import checkpoint, output, parallel, scenario as scenario_mod, signals
from .params import ParameterError
from .progress import Progress
from .scenario import Scenario
from .stepping import AdaptiveStepper, StepSizeError


class SolverError(RuntimeError):
    """The time integration could not continue; the message says where and why."""


class RunInterrupted(Exception):
    """The run was stopped by a signal: its outputs and checkpoint are in `out` (or, complete,
    the signal came while the finished run's results were written)."""

    def __init__(self, out: Path | None, strain: float, signum=None, complete: bool = False):
        self.out, self.strain, self.signum, self.complete = out, strain, signum, complete
        if complete:
            text = f"signal received while writing the results; the run is complete in {out}"
        else:
            where = f"; resume with: fem-gouge resume {out}" if out is not None else ""
            text = f"interrupted at strain {strain:.6g}{where}"
        super().__init__(text)

    def __reduce__(self):        # sent to the other ranks by fem_gouge.parallel.agree
        return (type(self), (self.out, self.strain, self.signum, self.complete))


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


# the problem class of each kind (Scenario.kind): module, class
PROBLEMS = {"homogeneous": ("point", "PointProblem"), "band": ("band", "BandProblem"),
            "layer": ("band", "BandProblem"), "elastic-layer": ("elastic", "ElasticLayerProblem")}


def problem_comm(scn: Scenario, comm=None):
    """The ranks a scenario's problem runs on: a homogeneous one alone (parallel.SELF), one on
    a mesh on comm (default: mpi4py's COMM_WORLD)."""
    if scn.dim == 0:
        return parallel.SELF
    return comm if comm is not None and comm is not parallel.SELF else parallel.mpi_world()


def build_problem(scn: Scenario, comm=None):
    """The problem of scn (PROBLEMS) on problem_comm(scn, comm)."""
    import importlib
    module, name = PROBLEMS[scn.kind]
    cls = getattr(importlib.import_module(f".{module}", __package__), name)
    return cls(scn, comm=problem_comm(scn, comm))


def milestone_strains(scn: Scenario) -> list[float]:
    """Strains the steps must land on (profiles, field output); those past the end are not
    reached, so a shorter run of a scenario keeps its other settings."""
    strains = set(scn.output.profiles) | set(scn.output.output_strains)
    return sorted(s for s in strains if s <= scn.loading.end_strain)


def series_columns(problem) -> tuple:
    return ("time", "strain") + tuple(problem.series_columns) + ("dt", "newton_its")


def simulate(scn: Scenario, problem=None, stepper=None, on_step=None,
             progress: Progress | None = None, needs_state=None, initial_row: bool = True):
    """Step `scn` to its end strain.  on_step(problem, row, info) is called for the initial
    state (info None; unless the stepper continues a run or initial_row is False: a run resumed
    from its first state) and for every accepted step, in
    order; row holds time, strain, the problem's columns, dt, newton_its.  The rows come in
    batches of up to problem.series_batch steps (the problem computes their outputs together),
    so when on_step sees a row the problem may already be further on: it is at that row's
    state only for the last row of a batch (info.step == stepper.state.steps), which
    needs_state(info) -> True forces for a step (and every milestone step is).
    Returns (series, stepper), series holding the rows of this call as numpy arrays."""
    problem = problem or build_problem(scn)
    stepper = stepper or AdaptiveStepper(problem, scn.stepper_options())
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

    if stepper.state.steps == 0 and initial_row:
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
        # the stepper's decisions are all-reduced: every rank fails here alike
        raise parallel.mark_collective(SolverError(
            f"{scn.name}: time integration failed at strain {stepper.state.t * g:.6g}: "
            f"{exc}")) from None
    finally:
        if progress is not None:
            progress.close()
    return {c: np.concatenate(v) if v else np.empty(0) for c, v in series.items()}, stepper


def run(scn, out=None, overrides=None, force=False, quiet=False, comm=None) -> RunResult:
    """Run a scenario and write DIR/series.csv, DIR/summary.json, plots (and, for band and layer
    scenarios, DIR/fields.xdmf and DIR/profiles/).  out=None runs without writing files.

    comm: the ranks of a band or layer run (default COMM_WORLD).  Under mpirun every decision
    that can fail is taken on rank 0 and shared (fem_gouge.parallel), so that every rank raises
    the same error; a homogeneous scenario is computed by rank 0 alone, the others wait for its
    result."""
    agreeing = comm if comm is not None else parallel.world()
    scn = parallel.agree(agreeing, resolve, scn, overrides)
    ranks = problem_comm(scn, comm)
    if ranks.size < agreeing.size:          # a homogeneous run under mpirun: rank 0 alone
        return parallel.agree(agreeing, _run, scn, out, force, quiet, ranks)
    return _run(scn, out, force, quiet, ranks)


def _run(scn: Scenario, out, force: bool, quiet: bool, comm) -> RunResult:
    claim = None
    if out is not None:
        claim = parallel.agree(comm, output.claim_new, Path(out), force,
                               {"options_sha256": checkpoint.scenario_hash(scn)})
    with signals.STOP.handled():
        try:
            problem = build_problem(scn, comm)
        except BaseException:
            if claim is not None and comm.rank == 0:
                claim.discard()
                claim.release()
            raise
        stepper = AdaptiveStepper(problem, scn.stepper_options())
        return _execute(scn, problem, stepper, claim, comm, quiet, prior=None)


def resume(directory, quiet=False, comm=None) -> RunResult:
    """Continue an interrupted run in DIR (or its staging directory, after a hard kill) from its
    checkpoint, on any number of ranks; appends to series.csv and fields.xdmf and ends as `run`
    does.  A checkpoint that cannot be used is refused before anything changes."""
    agreeing = comm if comm is not None else parallel.world()
    claim = parallel.agree(agreeing, output.claim_resume, Path(directory))
    ckpt = claim.stage / "checkpoint"
    with signals.STOP.handled():
        try:
            meta = parallel.agree(agreeing, _read_checkpoint_meta, claim)
            scn = parallel.agree(agreeing, scenario_mod.from_options, meta["scenario"])
            comm = problem_comm(scn, comm)
            if comm.size < agreeing.size:
                raise parallel.mark_collective(ParameterError(
                    f"{claim.out} is a homogeneous run: resume it without mpirun"))
            problem = build_problem(scn, comm)
            stepper = AdaptiveStepper(problem, scn.stepper_options())
            checkpoint.restore(ckpt, comm, stepper, problem)
            parallel.agree(comm, _rewind_outputs, claim.stage, meta)
        except BaseException:
            if agreeing.rank == 0:    # back as it was, with its checkpoint
                claim.put_back()
                claim.release()
            raise
        return _execute(scn, problem, stepper, claim, comm, quiet, prior=meta)


def _read_checkpoint_meta(claim) -> dict:
    """The checkpoint's meta.json, refused if it is not of the run its directory was made for
    (a checkpoint copied in from another run)."""
    try:
        meta = checkpoint.read_meta(claim.stage / "checkpoint")
    except FileNotFoundError:
        raise ParameterError(f"no checkpoint in {claim.out}") from None
    made_for = output.read_marker(claim.stage).get("options_sha256")
    if made_for is not None and meta.get("options_sha256") != made_for:
        raise ParameterError(f"the checkpoint in {claim.out} is not of the run that directory "
                             "was created for (other options): it was copied from another run")
    return meta


def _rewind_outputs(stage: Path, meta: dict):
    """series.csv and fields.xdmf back to the checkpoint's step (rank 0); a series shorter than
    the checkpoint's is refused, never continued with a gap."""
    rows = output.count_series_rows(stage / "series.csv")
    if rows < meta["series_rows"]:
        raise ParameterError(f"{stage / 'series.csv'} has {rows} rows, fewer than the "
                             f"{meta['series_rows']} of its checkpoint: it was edited or "
                             "damaged; the run cannot be continued without a gap")
    output.truncate_series(stage / "series.csv", meta["series_rows"])
    if (stage / "fields.xdmf").exists():
        output.truncate_xdmf(stage / "fields.xdmf", meta["t"])


def _execute(scn, problem, stepper, claim, comm, quiet, prior) -> RunResult:
    """Step to the end, writing into the claim's staging directory; finish, or on a signal stop
    cleanly (see module)."""
    rank = comm.rank
    stop = signals.STOP
    stage = claim.stage if claim is not None else None
    writers, on_step, needs_state = [], None, None
    if stage is not None:
        on_step, writers, needs_state = _file_callbacks(scn, problem, stepper, stage, rank,
                                                        comm, prior)
    t_wall = time.perf_counter()

    def on_step_and_signals(problem, row, info):
        if on_step is not None:
            on_step(problem, row, info)
        # a signal before the first step, or at the end of a batch (the problem's state is then
        # this row's, which the checkpoint saves)
        if (info is None or info.step == stepper.state.steps) and stop.requested(comm):
            raise _Stop

    status, series = "complete", None
    try:
        series, _ = simulate(scn, problem, stepper, on_step=on_step_and_signals,
                             progress=Progress(scn, quiet=quiet or rank != 0),
                             needs_state=needs_state, initial_row=prior is None)
    except _Stop:
        status = "interrupted"
    except BaseException as exc:
        _abandon(exc, claim, writers, rank, prior)
        raise
    strain = stepper.state.t * scn.loading.gdot
    with stop.finishing():
        wall = time.perf_counter() - t_wall + (prior or {}).get("wall_time_s", 0.0)
        for w in writers:
            w.close()
        stats = problem.stats()
        if claim is None:
            if status == "interrupted":
                raise parallel.mark_collective(RunInterrupted(None, strain, stop.signum))
            return RunResult(scenario=scn, series=series, out=None,
                             summary=_summary(scn, stepper, stats, series, wall, status))
        if status == "interrupted":
            _save_checkpoint(scn, problem, stepper, stage, comm, wall)
        summary, full = parallel.agree(comm, _finish, scn, stepper, stats, claim, series, wall,
                                       status, from_file=prior is not None or series is None)
    if status == "interrupted":
        raise parallel.mark_collective(RunInterrupted(claim.out, strain, stop.signum))
    if stop.signum is not None:        # arrived while the results were written: they are whole
        raise parallel.mark_collective(RunInterrupted(claim.out, strain, stop.signum,
                                                      complete=True))
    return RunResult(scenario=scn, series=full, summary=summary, out=claim.out)


def _abandon(exc, claim, writers, rank, prior):
    """After a failed or killed run: close the files if every rank is here (a collective
    error), and on rank 0 keep what can be resumed: a resumed run goes back to DIR as it was,
    a checkpoint of a new run stays in its staging directory unless the solver failed (it
    would fail again); anything else is deleted.  Says where in exc.kept."""
    if parallel.is_collective(exc) or isinstance(exc, SolverError):
        for w in writers:
            w.close()
    if claim is None or rank != 0:
        return
    if prior is not None:
        claim.put_back()
        exc.kept = claim.out
    elif output.has_checkpoint(claim.stage) and not isinstance(exc, SolverError):
        exc.kept = claim.out
    else:
        claim.discard()
    claim.release()


def _finish(scn, stepper, stats, claim, series, wall, status, from_file) -> tuple:
    """Rank 0: summary.json, plots, and the staging directory made DIR; (summary, series).
    The rows of an interrupted run, or of a resumed run before its restart, are only in
    series.csv (which rank 0 writes)."""
    stage = claim.stage
    try:
        full = output.read_series(stage / "series.csv") if from_file else series
        summary = _summary(scn, stepper, stats, full, wall, status)
        output.write_json(stage / "summary.json", summary)
        if scn.output.plots and status == "complete":
            draw_figures(scn, full, stage)
        claim.publish()
        if status == "complete":
            shutil.rmtree(claim.out / "checkpoint", ignore_errors=True)   # a finished run needs none
    finally:
        claim.release()
    return summary, full


def _save_checkpoint(scn, problem, stepper, stage, comm, wall):
    rows = stepper.state.steps + 1       # series.csv rows: the initial state and every step
    checkpoint.save(stage / "checkpoint", comm, stepper, problem,
                    {"scenario": scenario_mod.to_options(scn), "series_rows": rows,
                     "wall_time_s": wall})


def draw_figures(scn: Scenario, series: dict, directory: Path) -> list[Path]:
    """The PNG figures of a run of scn with these series (and profiles/ in directory), written
    into directory (fem_gouge.plots.plot_run); returns their paths."""
    from . import plots
    return plots.plot_run(scn, series, directory, companions=_companions(scn))


def plot(directory) -> list[Path]:
    """`fem-gouge plot DIR`: draw the figures of a complete run from its files (summary.json,
    series.csv, profiles/) into DIR, under the run lock of DIR.  Serial.  An interrupted run is
    refused: figures of its partial series would stay behind, stale, after its resume."""
    with output.locked_run(Path(directory)) as out:
        try:
            summary = json.loads((out / "summary.json").read_text())
            record = {"name": summary["scenario"], "kind": summary["kind"],
                      "description": summary.get("description", ""),
                      "options": summary["options"]}
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ParameterError(f"{out / 'summary.json'} cannot be read as a run's summary "
                                 f"({exc})") from None
        if summary.get("status") != "complete":
            raise ParameterError(f"{out} holds a run that is {summary.get('status')!r}, not "
                                 f"complete: finish it first (`fem-gouge resume {directory}`)")
        scn = scenario_mod.from_options(record)
        try:
            series = output.read_series(out / "series.csv")
        except (OSError, ValueError) as exc:
            raise ParameterError(f"{out / 'series.csv'} cannot be read ({exc})") from None
        if not series or len(next(iter(series.values()))) < 2:
            raise ParameterError(f"{out / 'series.csv'} has fewer than two rows: nothing to plot")
        return draw_figures(scn, series, out)


def _companions(scn: Scenario) -> dict:
    """Cheap comparison curves for the plots: a homogeneous run with breakage is drawn beside
    the same run without breakage (Fig. 2)."""
    if scn.dim != 0 or scn.params.kappa0 == 0.0:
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


def _summary(scn, stepper, stats, series, wall, status) -> dict:
    st = stepper.state
    columns = list(series)
    return {
        "scenario": scn.name, "kind": scn.kind, "description": scn.description,
        "status": status,
        "options": scn.options(),
        "columns": {c: output.UNITS.get(c, "?") for c in columns},
        "solver": {"integrator": stepper.options.method, "steps": st.steps,
                   "rejected_steps": st.rejected, "newton_failures": st.newton_failures,
                   "newton_iterations": st.newton_its, "wall_time_s": wall, **stats},
        "final": {c: float(series[c][-1]) for c in columns},
        "versions": output.versions(),
    }


class _Stop(Exception):
    """Raised between two steps when a stop was requested by a signal."""
