"""What the benchmark scripts share: the results file, machine information, the options every
script takes, and the rule for a failed case.

* Each script owns one key of benchmarks/results.json and rewrites only that key
  (read-modify-write, atomically: write_results).
* `--results PATH` puts the results (and the script's plot, beside them) somewhere else, e.g. a
  temporary file in a test; `--smoke` runs the script's smallest setting (one small case, one
  repeat): what tests/test_benchmarks.py runs.
* A failed case (a run that raises, a solver that gives up, a case process that exits non-zero)
  raises CaseFailed; main() then prints what failed and exits with status 1 without writing:
  the recorded results stay as they were (a study is only recorded whole).
* FEM_GOUGE_BENCH_FAIL=PATTERN (fnmatch, e.g. "*") makes every case whose label matches fail:
  how the tests check the rule above.
"""
from __future__ import annotations

import argparse
import datetime
import fnmatch
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results.json"
FAIL_ENV = "FEM_GOUGE_BENCH_FAIL"


class CaseFailed(Exception):
    """A case of a benchmark did not give its measurement."""


def check_injected(label: str):
    """Raise CaseFailed if FEM_GOUGE_BENCH_FAIL matches this case's label."""
    pattern = os.environ.get(FAIL_ENV)
    if pattern and fnmatch.fnmatchcase(label, pattern):
        raise CaseFailed(f"{label}: failure injected ({FAIL_ENV}={pattern})")


def options(ap: argparse.ArgumentParser, smoke: str) -> argparse.ArgumentParser:
    """Add --results (alias --out) and --smoke (help text `smoke`) to ap; parse with parse()."""
    ap.add_argument("--results", "--out", dest="results", type=Path, default=None,
                    help="the results file whose key this script rewrites (default "
                         "benchmarks/results.json; with --smoke a temporary file); its plot "
                         "goes beside it")
    ap.add_argument("--smoke", action="store_true", help=smoke)
    return ap


def parse(ap: argparse.ArgumentParser, argv=None) -> argparse.Namespace:
    """ap.parse_args, with the default --results: benchmarks/results.json, but never for a smoke
    run (its numbers are not a study's), which goes to a temporary directory instead."""
    args = ap.parse_args(argv)
    if args.results is None:
        args.results = RESULTS
        if args.smoke:
            args.results = Path(tempfile.mkdtemp(prefix="fem_gouge_smoke_")) / "results.json"
            print(f"smoke run: results in {args.results}", flush=True)
    return args


def run(main, argv=None) -> int:
    """main(argv) -> exit code, with CaseFailed turned into status 1 and a message."""
    try:
        return main(argv)
    except CaseFailed as exc:
        print(f"FAILED: {exc}\nnothing was written: the recorded results are as they were",
              file=sys.stderr, flush=True)
        return 1


def machine(**extra) -> dict:
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return dict(nproc=os.cpu_count(), cpu=cpu, platform=platform.platform(), **extra)


def now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def read_results(path: Path = RESULTS) -> dict:
    return json.loads(Path(path).read_text()) if Path(path).exists() else {}


def write_results(entry: dict, path: Path = RESULTS, key: str = ""):
    """Read-modify-write of one key only (the other keys are kept), atomically."""
    if not key:
        raise ValueError("write_results needs the script's key")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = read_results(path)
    data[key] = entry
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        json.dump(data, fh, indent=1)
        fh.write("\n")
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def mpirun(n: int, script, *args, timeout=3600) -> subprocess.CompletedProcess:
    """`mpirun -n n python script args` (as root, oversubscribed if need be), output captured."""
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    return subprocess.run(["mpirun", "-n", str(n), sys.executable, str(script), *map(str, args)],
                          env=env, capture_output=True, text=True, timeout=timeout)
