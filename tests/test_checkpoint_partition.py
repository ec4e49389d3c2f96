"""Checkpoints outlive the partition: a run killed on 1 or 2 MPI ranks resumes on 1 or 2 and
ends as the uninterrupted run to 1e-8 (series.csv, every column and row); a damaged, foreign
or mismatched checkpoint is refused, with exit code 2 and the same one-sentence message on
every rank, before anything is loaded.

The checkpoints are made deterministically: a run with --checkpoint-every N (a third of the
run) is killed with SIGKILL on every rank as soon as its first checkpoint is on disk, so it is
always the one after step N and `fem-gouge resume .<out>.partial` continues from it."""
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import meshio
import numpy as np
import pytest

from fem_gouge import checkpoint, energy, scenario
from fem_gouge.output import read_series
from fem_gouge.params import ParameterError

from conftest import FEM_GOUGE, mpirun

CASE = ["disorder-limited", "--set", "end_strain=0.3", "--set", "h_min=0.01", "--set", "h_max=0.05",
        "--set", "output_every=20", "--set", "rtol=5e-5", "--quiet"]
OTHER = CASE + ["--set", "rtol=1e-4"]           # the same case with other options
TIMEOUT = 60                                    # a refused resume ends on every rank by then
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1")


def _command(n, *args):
    cli = [str(FEM_GOUGE), *map(str, args)]
    return cli if n == 1 else ["mpirun", "-n", str(n), sys.executable, *cli]


def _fem_gouge(n, cwd, *args, timeout=300):
    return subprocess.run(_command(n, *args), cwd=cwd, env=ENV, capture_output=True, text=True,
                          timeout=timeout)


def _ranks(proc, n):
    """The processes running fem-gouge: proc itself, or the ranks mpirun started."""
    if n == 1:
        return [proc.pid]
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(proc.pid)], capture_output=True,
                         text=True).stdout
    return [int(pid) for pid in out.split()]


def _killed_run(tmp, n, out, every, case=CASE):
    """Run `case` on n ranks with a checkpoint every `every` steps and kill it (SIGKILL, every
    rank) once its first checkpoint is written; returns the staging directory left behind."""
    stage = tmp / f".{out}.partial"
    meta = stage / "checkpoint" / "meta.json"
    proc = subprocess.Popen(_command(n, "run", *case, "--out", out, "--checkpoint-every", every),
                            cwd=tmp, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    try:
        t0 = time.time()
        while not meta.exists():
            assert proc.poll() is None, "the run ended before its first checkpoint"
            assert time.time() - t0 < 300, "no checkpoint after 300 s"
            time.sleep(0.01)
    finally:
        for pid in _ranks(proc, n):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.communicate(timeout=60)
    assert json.loads(meta.read_text())["series_rows"] == every + 1
    return stage


def _copy(stage, tmp, out="run"):
    """A copy of a staging directory as tmp/.<out>.partial."""
    dst = tmp / f".{out}.partial"
    shutil.copytree(stage, dst)
    return dst


def _rows(run_dir) -> int:
    return len(read_series(run_dir / "series.csv")["time"])


def _data_file(ckpt):
    name, = json.loads((ckpt / "meta.json").read_text())["files"]
    return ckpt / name


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    """The uninterrupted run on 1 and on 2 ranks."""
    tmp = tmp_path_factory.mktemp("full")
    runs = {}
    for n in (1, 2):
        r = _fem_gouge(n, tmp, "run", *CASE, "--out", f"full{n}")
        assert r.returncode == 0, r.stderr
        runs[n] = tmp / f"full{n}"
    return runs


@pytest.fixture(scope="module")
def killed(tmp_path_factory, full):
    """Staging directories of runs killed after their first checkpoint, on 1 and on 2 ranks,
    and (key 'other') of the same case with other options on 1 rank."""
    tmp = tmp_path_factory.mktemp("killed")
    every = _rows(full[1]) // 3
    return {1: _killed_run(tmp, 1, "one", every), 2: _killed_run(tmp, 2, "two", every),
            "other": _killed_run(tmp, 1, "other", every, OTHER)}


# columns that are small differences of the energies: their round-off is that of the plastic work
OF_PLASTIC_WORK = (energy.RESIDUAL, energy.DIFFUSION)


def _rel_diffs(a, b) -> dict:
    """{column: max over the rows of |b - a| / |a|} of the series.csv of two runs (for
    OF_PLASTIC_WORK: / |plastic work of a|, at least 1e-12 of its largest: before the flow
    the plastic work is 0 while the diffusion work is 1e-15 J/m^3, whose last bits differ
    between partitions)."""
    sa, sb = read_series(a / "series.csv"), read_series(b / "series.csv")
    assert list(sa) == list(sb) and len(sa["time"]) == len(sb["time"])
    work = np.abs(np.asarray(sa["plastic_work"], dtype=float))
    work_scale = np.maximum(work, 1e-12 * work.max(initial=0.0))
    out = {}
    for c in sa:
        x, y = np.asarray(sa[c], dtype=float), np.asarray(sb[c], dtype=float)
        d = np.abs(y - x)
        scale = work_scale if c in OF_PLASTIC_WORK else np.abs(x)
        out[c] = float(np.divide(d, scale, out=np.where(d > 0, np.inf, 0.0),
                                 where=scale != 0).max())
    return out


@pytest.mark.mpi
@pytest.mark.parametrize("n_from, n_to", [(1, 2), (2, 1), (2, 2)])
def test_killed_run_resumes_on_another_number_of_ranks(tmp_path, full, killed, n_from, n_to):
    """On the same number of ranks the partition is the same (dolfinx's is deterministic) and
    the resumed run is the uninterrupted one to 1e-12, as on one rank.  On another number it
    differs by the round-off of the other partition.  It must be within 1e-8 of one of the
    uninterrupted runs (on 1 and on 2 ranks) in every column, and no further from either than
    those two differ from each other (twice that, plus 1e-8), column by column: how far two
    partitions drift apart depends on the machine's floating point (the step size control
    amplifies it in dt, the stress sensitivity d ln(gdot_pl)/d ln(s) ~ 30 in the plastic
    rates: 1.3e-8 in dt where the first bound of 5e-8 was set, 5.2e-8 on an AMD EPYC), which a
    fixed bound cannot follow.  The two uninterrupted runs agree to 1e-7."""
    stage = _copy(killed[n_from], tmp_path)
    r = _fem_gouge(n_to, tmp_path, "resume", stage.name, "--quiet")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "run"
    assert not stage.exists()
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"
    diffs = {n: _rel_diffs(full[n], out) for n in (1, 2)}
    worst = {n: max(d.values()) for n, d in diffs.items()}
    print(f"{n_from} -> {n_to} ranks: max relative difference from the uninterrupted run on 1 "
          f"rank {worst[1]:.3g} (dt {diffs[1]['dt']:.3g}), on 2 ranks {worst[2]:.3g} "
          f"(dt {diffs[2]['dt']:.3g})")
    if n_from == n_to:
        assert worst[n_to] <= 1e-12
    else:
        between = _rel_diffs(full[1], full[2])
        assert max(between.values()) <= 1e-7, repr(between)
        assert min(worst.values()) <= 1e-8
        for d in diffs.values():
            beyond = {c: (v, between[c]) for c, v in d.items() if v > 2 * between[c] + 1e-8}
            assert not beyond, f"(resumed, 1 vs 2 ranks) differences: {beyond}"
    readers = [meshio.xdmf.TimeSeriesReader(str(d / "fields.xdmf")) for d in (full[n_to], out)]
    for reader in readers:
        reader.read_points_cells()
    assert readers[0].num_steps == readers[1].num_steps


def _flip_a_byte(ckpt, killed):
    path = _data_file(ckpt)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _edit_meta(ckpt, killed):
    path = ckpt / "meta.json"
    meta = json.loads(path.read_text())
    meta["series_rows"] -= 1
    path.write_text(json.dumps(meta, indent=2))


def _data_of_another_run(ckpt, killed):
    """The data file of the run with other options, under this checkpoint's name."""
    shutil.copyfile(_data_file(killed["other"] / "checkpoint"), _data_file(ckpt))


DAMAGES = {"a flipped byte": (_flip_a_byte, "is damaged (its sha256 does not match"),
           "an edited meta.json": (_edit_meta, "meta.json was edited or is damaged"),
           "another run's data": (_data_of_another_run, "belongs to a run with other options")}


@pytest.mark.mpi
@pytest.mark.parametrize("n", [1, 2])
@pytest.mark.parametrize("damage", list(DAMAGES))
def test_bad_checkpoint_is_refused_on_every_rank(tmp_path, killed, damage, n):
    stage = _copy(killed[n], tmp_path)
    spoil, message = DAMAGES[damage]
    spoil(stage / "checkpoint", killed)
    series = (stage / "series.csv").read_bytes()
    r = _fem_gouge(n, tmp_path, "resume", stage.name, timeout=TIMEOUT)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("fem-gouge: error: ") == 1, r.stderr     # said once, for all ranks
    assert r.stderr.count(message) == 1, r.stderr
    assert stage.exists() and not (tmp_path / "run").exists()      # nothing was touched
    assert (stage / "series.csv").read_bytes() == series


MISMATCH_SCRIPT = textwrap.dedent('''
    import json, sys
    from mpi4py import MPI
    from fem_gouge import checkpoint, mesh as mesh_mod, scenario
    from fem_gouge.band import BandProblem
    from fem_gouge.params import ParameterError
    from fem_gouge.stepping import AdaptiveStepper

    ckpt, out = sys.argv[1], sys.argv[2]
    comm = MPI.COMM_WORLD
    scn = scenario.from_options(checkpoint.read_meta(ckpt)["scenario"])
    o = scn.mesh
    problems = {"options": (scn.with_options(rtol=1e-4), None),
                "mesh": (scn, mesh_mod.interval_mesh(comm, o.L, 2 * o.h_min, o.h_max,
                                                     o.fine_width)),
                "same": (scn, None)}
    result = {}
    for name, (s, mesh) in problems.items():
        prob = BandProblem(s, comm=comm, mesh=mesh)
        stepper = AdaptiveStepper(prob, s.stepper_options())
        u0 = prob.state().copy()
        try:
            checkpoint.restore(ckpt, comm, stepper, prob)
            result[name] = ("restored", stepper.state.steps)
        except ParameterError as exc:
            untouched = bool((prob.state() == u0).all()) and stepper.state.steps == 0
            result[name] = (str(exc), untouched)
    results = comm.gather(result, root=0)
    if comm.rank == 0:
        with open(out, "w") as f:
            json.dump(results, f)
''')


@pytest.mark.mpi
@pytest.mark.parametrize("n", [1, 2])
def test_checkpoint_of_other_options_or_mesh_is_refused_by_restore(tmp_path, killed, n):
    """Options and mesh are compared with the problem the checkpoint is restored into (the
    runner builds it from meta.json; a changed msh_file is what this catches there)."""
    script, out = tmp_path / "mismatch.py", tmp_path / "result.json"
    script.write_text(MISMATCH_SCRIPT)
    ckpt = killed[n] / "checkpoint"
    if n == 1:
        r = subprocess.run([sys.executable, script, ckpt, out], capture_output=True, text=True,
                           timeout=TIMEOUT)
    else:
        r = mpirun(n, script, ckpt, out, timeout=TIMEOUT)
    assert r.returncode == 0, r.stderr
    results = json.loads(out.read_text())
    assert len(results) == n and all(res == results[0] for res in results)
    res = results[0]
    assert "other options" in res["options"][0] and res["options"][1]
    assert "another mesh" in res["mesh"][0] and res["mesh"][1]
    steps = json.loads((ckpt / "meta.json").read_text())["series_rows"] - 1
    assert res["same"] == ["restored", steps]


# --- in-process: what meta.json and the data file can be, on one rank -----------------------
@pytest.fixture(scope="module")
def fresh():
    """A stepper and problem of CASE, as runner.resume builds them (rebuilt per use)."""
    from fem_gouge.runner import build_problem
    from fem_gouge.stepping import AdaptiveStepper

    def make(ckpt):
        scn = scenario.from_options(json.loads((ckpt / "meta.json").read_text())["scenario"])
        problem = build_problem(scn)
        return AdaptiveStepper(problem, scn.stepper_options()), problem
    return make


def _truncate(ckpt):
    path = _data_file(ckpt)
    path.write_bytes(path.read_bytes()[:1000])


def _remove_data(ckpt):
    _data_file(ckpt).unlink()


def _unparsable(ckpt):
    (ckpt / "meta.json").write_text('{"format": 3, "scenario": ')


def _foreign(ckpt):
    (ckpt / "meta.json").write_text(json.dumps({"title": "some other program's file"}))


def _other_format(ckpt):
    path = ckpt / "meta.json"
    meta = json.loads(path.read_text())
    meta["format"] = 99
    path.write_text(json.dumps(meta))


MORE_DAMAGES = {"truncated data": (_truncate, "is damaged", False),
                "missing data file": (_remove_data, "is missing", False),
                "unparsable meta.json": (_unparsable, "not valid JSON", True),
                "foreign meta.json": (_foreign, "not the meta.json of a fem_gouge checkpoint",
                                      True),
                "another format": (_other_format, "checkpoint format 99", True)}


@pytest.mark.parametrize("damage", list(MORE_DAMAGES))
def test_damaged_or_foreign_checkpoint_is_refused_before_loading(tmp_path, killed, fresh, damage):
    ckpt = _copy(killed[1], tmp_path) / "checkpoint"
    stepper, problem = fresh(ckpt)
    spoil, message, meta_itself = MORE_DAMAGES[damage]
    spoil(ckpt)
    if meta_itself:
        with pytest.raises(ParameterError, match=message):
            checkpoint.read_meta(ckpt)
    u0 = problem.state().copy()
    with pytest.raises(ParameterError, match=message) as exc:
        checkpoint.restore(ckpt, problem.comm, stepper, problem)
    assert "\n" not in str(exc.value)
    assert (problem.state() == u0).all() and stepper.state.steps == 0


def test_read_meta_without_checkpoint_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        checkpoint.read_meta(tmp_path)


def test_homogeneous_problem_resumes_through_the_same_functions(tmp_path):
    """PointProblem (serial, parallel.SELF): save, restore into a fresh one, continue bitwise; a
    flipped byte is refused as on a band."""
    from fem_gouge.point import PointProblem
    from fem_gouge.stepping import AdaptiveStepper
    scn = scenario.load("homogeneous-fast").with_options(end_strain=0.5)
    t_mid, t_end = 0.2 / scn.loading.gdot, 0.5 / scn.loading.gdot

    def fresh_run():
        problem = PointProblem(scn)
        return AdaptiveStepper(problem, scn.stepper_options()), problem

    stepper, problem = fresh_run()
    stepper.run(t_mid)
    meta = {"scenario": scenario.to_options(scn), "series_rows": stepper.state.steps + 1}
    checkpoint.save(tmp_path / "ckpt", problem.comm, stepper, problem, meta)
    stepper.run(t_end)
    resumed_stepper, resumed = fresh_run()
    assert checkpoint.read_meta(tmp_path / "ckpt")["series_rows"] == meta["series_rows"]
    checkpoint.restore(tmp_path / "ckpt", resumed.comm, resumed_stepper, resumed)
    resumed_stepper.run(t_end)
    assert resumed_stepper.state.steps == stepper.state.steps
    assert np.array_equal(resumed.state(), problem.state())
    assert resumed.series_row() == problem.series_row()

    _flip_a_byte(tmp_path / "ckpt", None)
    other_stepper, other = fresh_run()
    with pytest.raises(ParameterError, match="is damaged"):
        checkpoint.restore(tmp_path / "ckpt", other.comm, other_stepper, other)
