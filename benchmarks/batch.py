"""Batch throughput: band runs per second of fem_gouge.batch against one CLI process per run.

    .venv/bin/python benchmarks/batch.py            # 200 runs per batch case, 3 CLI runs (~2-5 min)
    .venv/bin/python benchmarks/batch.py --smoke    # 4 runs per batch case, 1 CLI run; no target

Target (issue 14 item 1): at least TARGET = 10 runs of the default disorder-limited band per
second on the 2 cores of the shared machine, with `Batch.map(..., jobs=2)`.

Cases, each the default disorder-limited band to strain 0.5 (no files but the CLI's, no plots):
  cli        `python -m fem_gouge.cli run disorder-limited --out DIR --force --quiet
             --set plots=false`, a fresh process per run (the JIT cache warm): the median wall
             time of --cli-runs runs, as runs/s;
  batch_1    Batch("disorder-limited").run({}) repeated in this process after one untimed run
             (mesh and JIT cache warm): runs / wall time, and the median time per run;
  batch_2    Batch.map of --runs empty option sets with jobs=2, timed from the call to its
             return (so starting the two worker processes, ~2-4 s, is included): runs/s;
  sample_2   the same with the first --runs sets of the default sensitivity sample (varied
             parameters: the runs take more steps), i.e. what `fem-gouge sensitivity` does.
The 1-min load average before and after is recorded: other users' processes on the 2 cores
slow every case alike.  So is the CPU time of each batch case (this process and, reaped by
map, its workers; worker start-up included): 2 / cpu_per_run_s is what 2 idle cores would give.

Writes results.json["batch"] (that key only).  Exit status: 0 the target is met (or --smoke),
1 a case failed (nothing written), 4 the target is missed (the measurement is written).
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (CaseFailed, check_injected, machine, now, options, parse, run,  # noqa: E402
                    write_results)

KEY = "batch"
TARGET = 10.0
RUNS = 200
CLI_RUNS = 3
SCENARIO = "disorder-limited"
EXIT_TARGET_MISSED = 4
REPO = Path(__file__).resolve().parents[1]


def cli_case(n: int) -> dict:
    """Median wall time of n fresh CLI processes (after one untimed, for the JIT cache)."""
    check_injected("cli")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "")
                                                        .split(os.pathsep) if p])
    walls = []
    with tempfile.TemporaryDirectory(prefix="fem_gouge_batch_") as tmp:
        cmd = [sys.executable, "-m", "fem_gouge.cli", "run", SCENARIO, "--out",
               str(Path(tmp) / "run"), "--force", "--quiet", "--set", "plots=false"]
        for i in range(n + 1):
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True,
                                  timeout=600)
            if proc.returncode != 0:
                raise CaseFailed(f"cli: exited with {proc.returncode}: {proc.stderr[-2000:]}")
            if i:
                walls.append(time.perf_counter() - t0)
    med = statistics.median(walls)
    return dict(runs=n, wall_s=walls, median_wall_s=med, runs_per_s=1.0 / med)


def batch_case(label: str, sets: list, jobs: int) -> dict:
    check_injected(label)
    from fem_gouge.batch import Batch
    batch = Batch(SCENARIO)
    if jobs == 1:
        batch.run({})                            # untimed: mesh, JIT cache
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0, c0 = time.perf_counter(), time.process_time()
    results = batch.map(sets, jobs=jobs)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)   # the workers, reaped by map
    cpu = time.process_time() - c0 + (after.ru_utime - children.ru_utime) \
        + (after.ru_stime - children.ru_stime)
    failed = [r.error for r in results if r.error]
    if failed:
        raise CaseFailed(f"{label}: {len(failed)} runs failed: {failed[0]}")
    entry = dict(runs=len(sets), jobs=jobs, wall_s=wall, runs_per_s=len(sets) / wall,
                 cpu_s=cpu, cpu_per_run_s=cpu / len(sets),
                 median_steps=statistics.median(r.steps for r in results))
    if jobs == 1:
        entry["median_run_s"] = statistics.median(r.wall_time_s for r in results)
    return entry


def main(argv=None) -> int:
    ap = options(argparse.ArgumentParser(description=__doc__.split("\n")[0]),
                 smoke="4 runs per batch case and 1 CLI run, the target not checked")
    ap.add_argument("--runs", type=int, default=RUNS, help="runs per batch case")
    ap.add_argument("--cli-runs", type=int, default=CLI_RUNS, help="CLI processes timed")
    args = parse(ap, argv)
    runs, cli_runs = (4, 1) if args.smoke else (args.runs, args.cli_runs)
    from fem_gouge import scenario, sensitivity
    from fem_gouge.logs import quiet_jit_logs
    quiet_jit_logs(False)
    bounds = sensitivity.ranges(scenario.load(SCENARIO))
    n_base = max(sensitivity.MIN_N, 1 << max(0, (runs // (len(bounds) + 2) - 1)).bit_length())
    sample = [dict(zip(bounds, map(float, x))) for x in sensitivity.sample(bounds, n_base)]
    load = [os.getloadavg()[0]]
    cases = {"cli": cli_case(cli_runs)}
    print(f"cli: {cases['cli']['runs_per_s']:.2f} runs/s", flush=True)
    for label, sets, jobs in (("batch_1", [{}] * runs, 1), ("batch_2", [{}] * runs, 2),
                              ("sample_2", sample[:runs], 2)):
        cases[label] = batch_case(label, sets, jobs)
        print(f"{label}: {cases[label]['runs_per_s']:.2f} runs/s", flush=True)
    load.append(os.getloadavg()[0])
    from fem_gouge import output
    entry = dict(cases=cases, target_runs_per_s=TARGET,
                 target_met=bool(cases["batch_2"]["runs_per_s"] >= TARGET),
                 load_average_1min=load, machine=machine(), versions=output.versions(),
                 date=now(), smoke=args.smoke, command=" ".join(sys.argv))
    write_results(entry, args.results, key=KEY)
    print(f"batch: {cases['batch_2']['runs_per_s']:.1f} runs/s with 2 workers (target "
          f"{TARGET:g}), {cases['cli']['runs_per_s']:.2f} runs/s as CLI processes; "
          f"results in {args.results}", flush=True)
    if not args.smoke and not entry["target_met"]:
        return EXIT_TARGET_MISSED
    return 0


if __name__ == "__main__":
    sys.exit(run(main))
