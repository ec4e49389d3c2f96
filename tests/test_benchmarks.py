"""Every benchmark script runs from a clean checkout at its smallest setting, and a benchmark with
a failed case exits non-zero and leaves the recorded results as they were (issue "One owner per
concern", item 9).

Each script runs in a subprocess, in tmp_path (also its TMPDIR: nothing left by an earlier run is
seen), with this checkout's fem_gouge first on PYTHONPATH.  Failures are injected with
FEM_GOUGE_BENCH_FAIL (benchmarks/common.py).  ~60-70 s in all on 2 cores, most of it the
work-precision smoke run (~15 s: truth, ladder, Richardson, head to head, memory run) and
scaling_2d (mpirun on 1 and 2 ranks).
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
# script -> its key of results.json
SCRIPTS = {"work_precision": "work_precision", "cost_per_step": "cost_per_step",
           "hard_cases": "hard_cases", "scaling_2d": "scaling_2d", "startup": "startup",
           "stacks": "stacks", "fit_roundtrip": "fit_roundtrip", "batch": "batch",
           "parallel_ceiling": "parallel_ceiling"}
RECORDED = {"other_study": {"recorded": True}}


def bench(tmp_path, script, *args, fail=None, bench_dir=BENCHMARKS, timeout=600):
    env = dict(os.environ, TMPDIR=str(tmp_path), OMPI_ALLOW_RUN_AS_ROOT="1",
               OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", OMPI_MCA_rmaps_base_oversubscribe="1",
               PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in os.environ.get(
                   "PYTHONPATH", "").split(os.pathsep) if p]))
    env.pop("FEM_GOUGE_BENCH_FAIL", None)
    if fail:
        env["FEM_GOUGE_BENCH_FAIL"] = fail
    return subprocess.run([sys.executable, str(bench_dir / f"{script}.py"), *map(str, args)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=timeout)


def _said(proc) -> str:
    return f"exit {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"


@pytest.mark.parametrize("script", SCRIPTS)
def test_smoke_run_writes_its_key_only(tmp_path, script):
    results = tmp_path / "out" / "results.json"
    results.parent.mkdir()
    results.write_text(json.dumps(RECORDED))
    proc = bench(tmp_path, script, "--smoke", "--results", results)
    assert proc.returncode == 0, _said(proc)
    data = json.loads(results.read_text())
    assert set(data) == {SCRIPTS[script], *RECORDED}
    assert data["other_study"] == RECORDED["other_study"]
    entry = data[SCRIPTS[script]]
    assert entry["date"] and entry["versions"]["fem_gouge"]
    assert [p.name for p in results.parent.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize("script", SCRIPTS)
def test_failed_case_exits_non_zero_and_keeps_the_results(tmp_path, script):
    results = tmp_path / "results.json"
    recorded = json.dumps({SCRIPTS[script]: {"recorded": True}, **RECORDED}).encode()
    results.write_bytes(recorded)
    proc = bench(tmp_path, script, "--smoke", "--results", results, fail="*")
    assert proc.returncode == 1, _said(proc)
    assert "FAILED" in proc.stderr and "failure injected" in proc.stderr, _said(proc)
    assert results.read_bytes() == recorded
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix in (".json", ".tmp")
                  or p.name.startswith(".")) == ["results.json"]


def test_scaling_2d_from_a_clean_copy_keeps_the_results_when_a_case_fails(tmp_path):
    """The 2-D study as its README says to re-measure one size (`--only 1e4`, the results file
    beside the script), from a copy of benchmarks/: a failed case exits non-zero and the recorded
    results stay.  (Before the fix the 1e4-cell cases failed on their second repeat, "a
    increased", and the script exited 0 with the failures written over the recorded cases.)"""
    copy = tmp_path / "benchmarks"
    copy.mkdir()
    for path in BENCHMARKS.glob("*.py"):
        shutil.copy(path, copy)
    recorded = json.dumps({"scaling_2d": {"cases": [{"cells": 10000, "recorded": True}]},
                           **RECORDED}).encode()
    (copy / "results.json").write_bytes(recorded)
    proc = bench(tmp_path, "scaling_2d", "--only", "1e4", fail="*", bench_dir=copy)
    assert proc.returncode != 0, _said(proc)
    assert (copy / "results.json").read_bytes() == recorded
