"""Time to first result: the whole process of the default run against the bare import floor.

    .venv/bin/python benchmarks/startup.py            # 7 alternating rounds (~30 s)
    .venv/bin/python benchmarks/startup.py --smoke    # 1 round, the target not checked

Target (issue "One owner per concern", item 8): the wall time of the whole process
`fem-gouge run disorder-limited --out DIR --force --quiet` at most TARGET = 1.5 x that of the
import floor `python -c "import dolfinx, gmsh, mpi4py.MPI"` (what any run must load).  The default run draws no
figures since they were measured to cost more than the whole margin (matplotlib's import ~0.3 s
and drawing the four PNGs ~0.35 s against a 0.5 x floor ~0.5 s budget): they are drawn by
`run --plots` or afterwards by `fem-gouge plot DIR`.

Method: each command is a fresh process (`python -c ...` and `python -m fem_gouge.cli run ...`,
the same interpreter, cwd a temporary directory, this checkout's fem_gouge first on PYTHONPATH),
timed from fork to exit (wall, time.perf_counter around subprocess.run) and by its CPU time
(user + system, from RUSAGE_CHILDREN).  The commands alternate within each of --rounds rounds,
and the order flips every round, so that a varying load on a shared machine hits all alike; the
medians are compared.  Beside them the same run with its figures (`--plots`) and `fem-gouge
plot DIR` on the finished run say what the figures cost.  One untimed warm-up of each command first: the JIT cache of the forms,
the byte-code caches (PYTHONDONTWRITEBYTECODE is removed from the children's environment, as an
installed package has its .pyc files, like the floor's Debian packages) and the OS file cache.

Writes results.json["startup"] (that key only).  Exit status: 0 the target is met, 1 a command
failed (nothing written), 4 the target is missed (the measurement is written all the same).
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

KEY = "startup"
TARGET = 1.5
ROUNDS = 7
SCENARIO = "disorder-limited"
EXIT_TARGET_MISSED = 4
REPO = Path(__file__).resolve().parents[1]


def commands(out: Path) -> dict:
    py = sys.executable
    run_cmd = [py, "-m", "fem_gouge.cli", "run", SCENARIO, "--out", str(out), "--force",
               "--quiet"]
    return {"floor": [py, "-c", "import dolfinx, gmsh, mpi4py.MPI"],
            "run": run_cmd,
            "run_with_plots": run_cmd + ["--plots"],
            "plot": [py, "-m", "fem_gouge.cli", "plot", str(out)]}


def child_env() -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "")
                                                        .split(os.pathsep) if p])
    return env


def timed(name: str, cmd: list, cwd: Path, env: dict) -> tuple[float, float]:
    """(wall s, CPU s) of one fresh process; CaseFailed if it fails."""
    check_injected(name)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise CaseFailed(f"{name}: {' '.join(cmd)} exited with {proc.returncode}:\n"
                         f"{proc.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def measure(rounds: int, names: list, log) -> dict:
    with tempfile.TemporaryDirectory(prefix="fem_gouge_startup_") as tmp:
        tmp = Path(tmp)
        cmds = {k: v for k, v in commands(tmp / "run").items() if k in names}
        env = child_env()
        for name, cmd in cmds.items():                       # warm-up, untimed
            timed(name, cmd, tmp, env)
        wall = {k: [] for k in cmds}
        cpu = {k: [] for k in cmds}
        load = [os.getloadavg()[0]]
        for i in range(rounds):
            order = list(cmds) if i % 2 == 0 else list(reversed(cmds))
            for name in order:
                w, c = timed(name, cmds[name], tmp, env)
                wall[name].append(w)
                cpu[name].append(c)
            load.append(os.getloadavg()[0])
            log(f"round {i + 1}/{rounds}: " + ", ".join(f"{k} {wall[k][-1]:.2f} s" for k in cmds))
    med = {k: statistics.median(v) for k, v in wall.items()}
    med_cpu = {k: statistics.median(v) for k, v in cpu.items()}
    entry = dict(
        commands={k: " ".join(Path(a).name if a == sys.executable else a for a in v)
                  for k, v in commands(Path("DIR")).items() if k in names},
        rounds=rounds, wall_s=wall, cpu_s=cpu, median_wall_s=med, median_cpu_s=med_cpu,
        ratio=med["run"] / med["floor"], ratio_cpu=med_cpu["run"] / med_cpu["floor"],
        target=TARGET, load_average_1min=load)
    if "run_with_plots" in med:
        entry["plots_wall_s"] = med["run_with_plots"] - med["run"]
        entry["ratio_with_plots"] = med["run_with_plots"] / med["floor"]
    entry["target_met"] = bool(entry["ratio"] <= TARGET)
    return entry


def main(argv=None) -> int:
    ap = options(argparse.ArgumentParser(description=__doc__.split("\n")[0]),
                 smoke="one round of the floor and the run, the target not checked")
    ap.add_argument("--rounds", type=int, default=ROUNDS)
    args = parse(ap, argv)
    log = lambda msg: print(msg, flush=True)  # noqa: E731
    names = ["floor", "run"] if args.smoke else ["floor", "run", "run_with_plots", "plot"]
    entry = measure(1 if args.smoke else args.rounds, names, log)
    import dolfinx, gmsh, mpi4py, petsc4py  # noqa: F401,E401  (so that versions() names them)
    from fem_gouge import output
    entry.update(machine=machine(), versions=output.versions(), date=now(), smoke=args.smoke,
                 command=" ".join(sys.argv))
    write_results(entry, args.results, key=KEY)
    med = entry["median_wall_s"]
    log(f"floor {med['floor']:.2f} s, default run {med['run']:.2f} s (medians of "
        f"{entry['rounds']}): ratio {entry['ratio']:.2f} (CPU {entry['ratio_cpu']:.2f}), target "
        f"{TARGET}: {'met' if entry['target_met'] else 'MISSED'}"
        + (f"; with --plots {med['run_with_plots']:.2f} s (ratio "
           f"{entry['ratio_with_plots']:.2f}), `fem-gouge plot DIR` {med['plot']:.2f} s"
           if "run_with_plots" in med else "")
        + f"; wrote {args.results}")
    if args.smoke or entry["target_met"]:
        return 0
    return EXIT_TARGET_MISSED


if __name__ == "__main__":
    sys.exit(run(main))
