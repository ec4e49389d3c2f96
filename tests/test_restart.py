"""Checkpoint and restart: an interrupted run closes its files cleanly, says how to resume, and
a resumed run equals an uninterrupted one to 1e-12."""
import json
import signal
import subprocess
import time

import meshio
import pytest

from fem_gouge.output import read_series

from conftest import FEM_GOUGE, assert_same_run

CASE = ["disorder-limited", "--set", "end_strain=0.3", "--set", "h_min=0.01", "--set", "h_max=0.05",
        "--set", "output_every=20", "--set", "rtol=5e-5", "--quiet"]


def _start(tmp_path, out, *extra):
    return subprocess.Popen([str(FEM_GOUGE), "run", *CASE, "--out", out, *extra], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_rows(path, n, proc, timeout=300):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if path.exists() and sum(1 for _ in open(path)) > n:
            return
        assert proc.poll() is None, "the run ended before it could be interrupted"
        time.sleep(0.05)
    raise TimeoutError


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("full")
    r = subprocess.run([str(FEM_GOUGE), "run", *CASE, "--out", "full"], cwd=tmp, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    return tmp / "full"


def _rows(run_dir) -> int:
    return len(read_series(run_dir / "series.csv")["time"])


def test_interrupted_run_resumes_to_the_uninterrupted_result(tmp_path, uninterrupted):
    third = _rows(uninterrupted) // 3
    proc = _start(tmp_path, "run")
    _wait_for_rows(tmp_path / ".run.partial" / "series.csv", third, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert "resume with: fem-gouge resume run" in err
    out = tmp_path / "run"
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    rows = read_series(out / "series.csv")                 # valid CSV up to the last step
    assert third < len(rows["time"]) < _rows(uninterrupted)
    reader = meshio.xdmf.TimeSeriesReader(str(out / "fields.xdmf"))
    reader.read_points_cells()
    assert reader.num_steps >= 2 and reader.read_data(reader.num_steps - 1)[1]["a"].size > 0

    r = subprocess.run([str(FEM_GOUGE), "resume", "run", "--quiet"], cwd=tmp_path,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"
    assert not (out / "checkpoint").exists()
    assert_same_run(uninterrupted, out)


def test_killed_run_resumes_from_its_last_periodic_checkpoint(tmp_path, uninterrupted):
    every = _rows(uninterrupted) // 8
    proc = _start(tmp_path, "run", "--checkpoint-every", str(every))
    stage = tmp_path / ".run.partial"
    _wait_for_rows(stage / "series.csv", _rows(uninterrupted) // 3, proc)
    proc.kill()                                            # no chance to clean up
    proc.wait()
    meta = json.loads((stage / "checkpoint" / "meta.json").read_text())
    assert meta["series_rows"] % every == 1                # the initial row + N x every steps
    r = subprocess.run([str(FEM_GOUGE), "resume", ".run.partial", "--quiet"], cwd=tmp_path,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert not stage.exists()
    assert_same_run(uninterrupted, tmp_path / "run")


def test_resume_without_checkpoint_is_a_clear_error(cli, tmp_path, uninterrupted):
    r = cli("resume", uninterrupted)
    assert r.returncode == 2 and "no checkpoint" in r.stderr


def test_checkpoint_of_another_version_is_a_clear_error(cli, tmp_path):
    """A checkpoint without the current format number (session 1 wrote BDF2 histories) is
    refused with a message, not a KeyError."""
    (tmp_path / "old" / "checkpoint").mkdir(parents=True)
    (tmp_path / "old" / "checkpoint" / "meta.json").write_text(json.dumps({"ranks": 1, "t": 1.0}))
    (tmp_path / "old" / ".fem_gouge-run").write_text("{}")      # a run directory of ours
    r = cli("resume", "old")
    assert r.returncode == 2 and "checkpoint format 1" in r.stderr


TRANSIENT = ["--set", "closure=transient", "--set", "T_law=tanh", "--set", "rho=1e-4",
             "--set", "h_min=0.02", "--set", "h_max=0.1", "--set", "end_strain=0.2"]


def test_interrupted_transient_run_resumes_to_the_uninterrupted_result(tmp_path):
    """The transient closure's Lambda and mu are in the checkpoint: a resumed run equals an
    uninterrupted one to 1e-12 (series and fields, Lambda and m among them)."""
    r = subprocess.run([str(FEM_GOUGE), "run", *CASE, *TRANSIENT, "--out", "full"], cwd=tmp_path,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    full = tmp_path / "full"
    proc = _start(tmp_path, "run", *TRANSIENT)
    _wait_for_rows(tmp_path / ".run.partial" / "series.csv", _rows(full) // 2, proc)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=120)
    assert proc.returncode == 130
    r = subprocess.run([str(FEM_GOUGE), "resume", "run", "--quiet"], cwd=tmp_path,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert_same_run(full, tmp_path / "run")
    with meshio.xdmf.TimeSeriesReader(str(tmp_path / "run" / "fields.xdmf")) as reader:
        reader.read_points_cells()
        assert {"Lambda", "m"} <= set(reader.read_data(reader.num_steps - 1)[1])


def test_an_option_added_at_its_neutral_value_keeps_the_scenario_hash():
    """A checkpoint written before [mesh] ends and columns existed carries the hash of the
    options without them; with ends = 'free' and columns = false (what those runs did) the hash
    is still that one, so the checkpoint resumes; ends = 'periodic' or columns = true is another
    scenario."""
    from fem_gouge import checkpoint, scenario
    scn = scenario.load("elastic-weak-spot").with_options(columns=False)
    before = scenario.to_options(scn)
    assert before["options"].pop("ends") == "free"
    assert before["options"].pop("columns") is False
    assert checkpoint.scenario_hash(scn) == \
        checkpoint._sha256_text(checkpoint._canonical(before))
    for other in (dict(ends="periodic"), dict(columns=True)):
        assert checkpoint.scenario_hash(scn.with_options(**other)) != \
            checkpoint.scenario_hash(scn)
