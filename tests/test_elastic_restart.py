"""Checkpoints of kind 'elastic-layer' (a small weak-spot layer, 180 cells): an interrupted run
resumes to the uninterrupted result to 1e-12 on the same number of ranks (series.csv and the
last fields, the boundary work and the plastic strain field among them); a checkpoint of one
rank resumes on two and one of two ranks (a Ctrl-C to mpirun) on one, within twice the
difference of the uninterrupted runs on 1 and 2 ranks (plus 1e-8); a checkpoint of another
kind or another mesh is refused.

The interruptions are deterministic: tests/fault_injection.py sends SIGINT or SIGKILL at a given
accepted step, or pauses every rank there until mpirun is sent SIGINT."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from fem_gouge import checkpoint, energy, scenario
from fem_gouge.output import read_series
from fem_gouge.params import ParameterError

from conftest import FEM_GOUGE, ROOT, assert_same_run

SMALL = ["elastic-weak-spot", "--set", "W=0.5", "--set", "h_min=0.1", "--set", "h_max=0.25",
         "--set", "correlation_length=0.1", "--quiet"]
# adaptive steps through the nucleation of the band (~490 steps, ~1 s on one rank)
ADAPTIVE = SMALL + ["--set", "end_strain=0.2"]
# 48 fixed BDF2 steps from just below yield (s_init = 14.5 MPa < s0): on 1 and on 2 ranks the
# runs agree to ~1e-10 (step-size control would amplify a Newton iteration more or less on one
# partition into different steps after the nucleation)
FIXED = SMALL + ["--set", "s_init=14.5e6", "--set", "end_strain=0.024", "--set", "fixed_dt=true",
                 "--set", "integrator=bdf2", "--set", "dt_initial_strain=5e-4",
                 "--set", "output_strains=[]", "--set", "profiles=[]"]
INJECT = ROOT / "tests" / "fault_injection.py"
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1")
TIMEOUT = 300


def _command(n, *args, fault=None):
    """fem-gouge ARGS on n ranks; fault = (RANK, STEP, KIND) of tests/fault_injection.py."""
    cli = [str(FEM_GOUGE), *map(str, args)] if fault is None else \
        [sys.executable, str(INJECT), *map(str, fault), "--", *map(str, args)]
    if n == 1:
        return cli
    return ["mpirun", "-n", str(n), *(cli if fault is not None else [sys.executable, *cli])]


def _fem_gouge(n, cwd, *args, fault=None):
    return subprocess.run(_command(n, *args, fault=fault), cwd=cwd, env=ENV, capture_output=True,
                          text=True, timeout=TIMEOUT)


def _rows(run_dir) -> int:
    return len(read_series(run_dir / "series.csv")["time"])


@pytest.fixture(scope="module")
def adaptive(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("adaptive")
    r = _fem_gouge(1, tmp, "run", *ADAPTIVE, "--out", "full")
    assert r.returncode == 0, r.stderr
    return tmp / "full"


def test_interrupted_run_resumes_to_the_uninterrupted_result(tmp_path, adaptive):
    step = _rows(adaptive) // 3                 # in the nucleation (strain ~0.157)
    r = _fem_gouge(1, tmp_path, "run", *ADAPTIVE, "--out", "run", fault=(0, step, "SIGINT@steps"))
    assert r.returncode == 130, r.stderr
    assert "resume with: fem-gouge resume run" in r.stderr
    out = tmp_path / "run"
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    assert _rows(out) == step + 1
    r = _fem_gouge(1, tmp_path, "resume", "run")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"
    assert not (out / "checkpoint").exists()
    assert_same_run(adaptive, out)


def test_killed_run_resumes_from_its_last_periodic_checkpoint(tmp_path, adaptive):
    every = _rows(adaptive) // 8
    r = _fem_gouge(1, tmp_path, "run", *ADAPTIVE, "--out", "run", "--checkpoint-every", every,
                   fault=(0, 3 * every + 5, "kill"))
    assert r.returncode == -signal.SIGKILL
    stage = tmp_path / ".run.partial"
    assert json.loads((stage / "checkpoint" / "meta.json").read_text())["series_rows"] \
        == 3 * every + 1
    r = _fem_gouge(1, tmp_path, "resume", stage.name)
    assert r.returncode == 0, r.stderr
    assert_same_run(adaptive, tmp_path / "run")


# --- across partitions ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fixed(tmp_path_factory):
    """The FIXED run uninterrupted on 1 and on 2 ranks."""
    tmp = tmp_path_factory.mktemp("fixed")
    for n in (1, 2):
        r = _fem_gouge(n, tmp, "run", *FIXED, "--out", f"full{n}")
        assert r.returncode == 0, r.stderr
    return {n: tmp / f"full{n}" for n in (1, 2)}


# columns that are small differences of the energies: their round-off is that of the plastic work
OF_PLASTIC_WORK = (energy.RESIDUAL, energy.DIFFUSION)


def _diffs(a, b) -> dict:
    """{column: max over the rows of |b - a|, divided by the column's largest |a| (for
    OF_PLASTIC_WORK: the largest plastic work)} of the series.csv of two runs; newton_its, an
    iteration count that two partitions may differ in by one, left out."""
    sa, sb = read_series(a / "series.csv"), read_series(b / "series.csv")
    assert list(sa) == list(sb) and len(sa["time"]) == len(sb["time"])
    out = {}
    for c in sa:
        if c == "newton_its":
            continue
        x, y = np.asarray(sa[c], dtype=float), np.asarray(sb[c], dtype=float)
        scale = np.abs(sa["plastic_work"] if c in OF_PLASTIC_WORK else x).max()
        d = np.abs(y - x).max()
        out[c] = d / scale if scale > 0 else (np.inf if d > 0 else 0.0)
    return out


def _assert_resumed_across_partitions(fixed, out):
    """out, resumed on another number of ranks, is no further from either uninterrupted run
    than twice those two differ from each other (plus 1e-8), column by column (the criterion
    of tests/test_checkpoint_partition.py); the two agree to 1e-8 where it matters."""
    between = _diffs(fixed[1], fixed[2])
    assert max(between[c] for c in ("stress", "chi_center", "a_center", "gdot_pl_center",
                                    "plastic_work", "elastic_energy", "boundary_work")) <= 1e-8
    for n in (1, 2):
        d = _diffs(fixed[n], out)
        worst = max(d, key=d.get)
        print(f"resumed vs {n} rank(s): largest difference {d[worst]:.3g} ({worst}; 1 vs 2 "
              f"ranks: {between[worst]:.3g}), stress {d['stress']:.3g}, boundary_work "
              f"{d['boundary_work']:.3g}")
        beyond = {c: (v, between[c]) for c, v in d.items() if v > 2 * between[c] + 1e-8}
        assert not beyond, f"(resumed vs {n} rank(s), 1 vs 2 ranks) differences: {beyond}"


@pytest.mark.mpi
def test_checkpoint_of_one_rank_resumes_on_two(tmp_path, fixed):
    every = _rows(fixed[1]) // 3
    r = _fem_gouge(1, tmp_path, "run", *FIXED, "--out", "run", "--checkpoint-every", every,
                   fault=(0, every + 2, "kill"))
    assert r.returncode == -signal.SIGKILL
    stage = tmp_path / ".run.partial"
    meta = json.loads((stage / "checkpoint" / "meta.json").read_text())
    assert meta["ranks"] == 1 and meta["series_rows"] == every + 1
    r = _fem_gouge(2, tmp_path, "resume", stage.name, "--quiet")
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["status"] == "complete"
    _assert_resumed_across_partitions(fixed, tmp_path / "run")


@pytest.mark.mpi
def test_sigint_to_mpirun_stops_cleanly_and_resumes_on_one_rank(tmp_path, fixed):
    """Ctrl-C to `mpirun -n 2` (which sends SIGTERM to the ranks) while both ranks are at step
    16: the run ends within seconds, every rank having left by the runner's path (no
    traceback), as an interrupted run with a checkpoint of 2 ranks, which resumes on 1.  (The
    ranks' "resume with" line is not asserted: Open MPI 5's mpirun, Debian 13's, stops
    forwarding the ranks' stderr once it is interrupted; test_hostile's mpi-sigint case does
    the same.)"""
    gate = tmp_path / "gate"
    proc = subprocess.Popen(_command(2, "run", *FIXED, "--out", "run",
                                     fault=(-1, 16, f"pause:{gate}")),
                            cwd=tmp_path, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        t0 = time.monotonic()
        while not all(gate.with_name(f"gate.paused{r}").exists() for r in (0, 1)):
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() - t0 < TIMEOUT, "the ranks never reached step 16"
            time.sleep(0.02)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    print(f"mpirun ended {time.monotonic() - t0:.1f} s after SIGINT (exit {proc.returncode})")
    assert proc.returncode != 0 and "Traceback" not in err, err
    out = tmp_path / "run"
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    meta = json.loads((out / "checkpoint" / "meta.json").read_text())
    assert meta["ranks"] == 2 and meta["series_rows"] in (17, 18)
    r = _fem_gouge(1, tmp_path, "resume", "run", "--quiet")
    assert r.returncode == 0, r.stderr
    _assert_resumed_across_partitions(fixed, out)


# --- refused: another kind, another mesh ------------------------------------------------------
def _run_and_save(problem, scn, directory) -> int:
    """Five first steps of problem and its checkpoint in directory; the steps taken."""
    from fem_gouge.stepping import AdaptiveStepper
    stepper = AdaptiveStepper(problem, scn.stepper_options())
    stepper.run(5 * scn.solver.dt_initial_strain / scn.loading.gdot)
    checkpoint.save(directory, problem.comm, stepper, problem,
                    {"scenario": scenario.to_options(scn),
                     "series_rows": stepper.state.steps + 1})
    return stepper.state.steps


def _restore(directory, scn, problem):
    from fem_gouge.stepping import AdaptiveStepper
    stepper = AdaptiveStepper(problem, scn.stepper_options())
    checkpoint.restore(directory, problem.comm, stepper, problem)
    return stepper


def _refused(directory, scn, problem, message):
    """restore() raises a one-line ParameterError containing message and loads nothing."""
    u0 = problem.state().copy()
    with pytest.raises(ParameterError, match=message) as exc:
        _restore(directory, scn, problem)
    assert "\n" not in str(exc.value)
    assert np.array_equal(problem.state(), u0) and problem.t == 0.0


def test_checkpoint_of_another_kind_or_mesh_is_refused(tmp_path):
    from mpi4py import MPI
    from fem_gouge import mesh as mesh_mod
    from fem_gouge.band import BandProblem
    from fem_gouge.elastic import ElasticLayerProblem
    comm = MPI.COMM_SELF
    elastic = scenario.load("elastic-weak-spot").with_options(W=0.5, h_min=0.1, h_max=0.25,
                                                                correlation_length=0.1)
    layer = scenario.load("layer-2d").with_options(h_min=0.1, h_max=0.25, nx=0)
    steps = _run_and_save(ElasticLayerProblem(elastic, comm=comm), elastic, tmp_path / "elastic")
    _run_and_save(BandProblem(layer, comm=comm), layer, tmp_path / "layer")

    _refused(tmp_path / "elastic", layer, BandProblem(layer, comm=comm),
             "of a run of kind 'elastic-layer', not of this run's kind 'layer'")
    _refused(tmp_path / "layer", elastic, ElasticLayerProblem(elastic, comm=comm),
             "of a run of kind 'layer', not of this run's kind 'elastic-layer'")
    finer = mesh_mod.from_options(comm, elastic.with_options(h_min=0.08).mesh, layer=True)
    _refused(tmp_path / "elastic", elastic, ElasticLayerProblem(elastic, comm=comm, mesh=finer),
             "was written on another mesh")
    problem = ElasticLayerProblem(elastic, comm=comm)            # the right one loads
    assert _restore(tmp_path / "elastic", elastic, problem).state.steps == steps > 0
    assert problem.t > 0
