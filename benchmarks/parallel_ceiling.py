"""What 2 ranks can gain on this machine at best, beside what the elastic layer's solver gains.

    .venv/bin/python benchmarks/parallel_ceiling.py              # 8 alternating pairs (~10 min)
    .venv/bin/python benchmarks/parallel_ceiling.py --smoke      # 1 pair, small work, no solver

The ceiling: the same perfectly parallel work (a floating-point loop in the interpreter, no
memory traffic, no communication) done by one rank, or split evenly over two, each a fresh
`mpirun -n R` process; once with a barrier after every chunk of ~5 ms (as a bulk-synchronous
solver meets a reduction or a matrix assembly every few ms, and then waits for its slowest rank)
and once with one barrier at the end.  The solver: `benchmarks/elastic_scaling.py --cells
SOLVER_CELLS --solvers krylov` (its wall time per step, pooled over the runs).  1- and 2-rank
processes alternate, the order flipping every pair, so that a load or a speed that varies over
minutes hits both alike; the ratios are of medians.

The point (issue 16 item 4 asks 2 ranks >= 1.7x at 1e5 cells): no solver scales better than its
own perfectly parallel work does here, so the ceiling is the scale against which the solver's
ratio is read.

Writes results.json["parallel_ceiling"] (that key only).  Exit status 0, or 1 if a run failed
(nothing written).
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import (CaseFailed, check_injected, machine, mpirun, now, options,  # noqa: E402
                    parse, run, write_results)

KEY = "parallel_ceiling"
PAIRS = 8
CHUNKS, CHUNK_WORK = 400, 50_000          # loop iterations per chunk: 4-6 ms on one rank
SOLVER_CELLS, SOLVER_STEPS = 1e5, 5


def spin(chunks: int, work: int, barrier_every_chunk: bool) -> float:
    """Wall time of this rank's share of `chunks` chunks of `work` iterations (collective)."""
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    x = 0.0
    comm.barrier()
    t = time.perf_counter()
    for _ in range(chunks // comm.size):
        for i in range(work):
            x += math.exp(-i * 1e-9)
        if barrier_every_chunk:
            comm.barrier()
    comm.barrier()
    return time.perf_counter() - t


def case(args) -> int:
    """One process of the ceiling (under mpirun): prints {"wall_s": ...} from rank 0."""
    from mpi4py import MPI
    wall = spin(args.chunks, args.work, args.barrier)
    if MPI.COMM_WORLD.rank == 0:
        print(json.dumps({"wall_s": wall}), flush=True)
    return 0


def last_json(proc, label: str) -> dict:
    if proc.returncode != 0:
        raise CaseFailed(f"{label}: mpirun exited with {proc.returncode}:\n{proc.stderr[-2000:]}")
    return json.loads([line for line in proc.stdout.splitlines() if line.startswith("{")][-1])


def measure(pairs: int, chunks: int, work: int, solver_cells: float, log) -> dict:
    walls = {v: {1: [], 2: []} for v in ("barrier_every_chunk", "one_barrier")}
    steps = {1: [], 2: []}
    for p in range(pairs):
        for ranks in ((1, 2) if p % 2 == 0 else (2, 1)):
            for variant, flag in (("barrier_every_chunk", ["--barrier"]), ("one_barrier", [])):
                label = f"spin {variant} {ranks} rank(s)"
                check_injected(label)
                proc = mpirun(ranks, __file__, "--case", "--chunks", chunks, "--work", work, *flag)
                walls[variant][ranks].append(last_json(proc, label)["wall_s"])
            if solver_cells:
                label = f"elastic_scaling {solver_cells:g} cells {ranks} rank(s)"
                check_injected(label)
                proc = mpirun(ranks, HERE / "elastic_scaling.py", "--cells", solver_cells,
                              "--solvers", "krylov", "--steps", SOLVER_STEPS)
                steps[ranks] += last_json(proc, label)["s_per_step"]
        log(f"pair {p + 1}/{pairs}: " + ", ".join(
            f"{v} {w[1][-1]:.2f}/{w[2][-1]:.2f} s" for v, w in walls.items())
            + (f", solver {steps[1][-1]:.2f}/{steps[2][-1]:.2f} s a step" if solver_cells else ""))

    def summary(samples: dict) -> dict:
        med = {r: statistics.median(v) for r, v in samples.items()}
        return dict(samples={str(r): v for r, v in samples.items()},
                    median={str(r): m for r, m in med.items()}, ratio=med[1] / med[2])
    entry = dict(pairs=pairs, chunks=chunks, chunk_work=work,
                 ceiling={v: summary(w) for v, w in walls.items()})
    if solver_cells:
        entry["solver"] = dict(cells=solver_cells, steps_per_run=SOLVER_STEPS,
                               s_per_step=summary(steps))
        entry["solver_ratio_over_ceiling"] = (entry["solver"]["s_per_step"]["ratio"]
                                              / entry["ceiling"]["barrier_every_chunk"]["ratio"])
    return entry


def main(argv=None) -> int:
    ap = options(argparse.ArgumentParser(description=__doc__.split("\n")[0]),
                 smoke="one pair of small work, without the solver")
    ap.add_argument("--pairs", type=int, default=PAIRS)
    ap.add_argument("--solver-cells", type=float, default=SOLVER_CELLS,
                    help="cells of the solver's runs (0: the ceiling only)")
    ap.add_argument("--case", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--chunks", type=int, default=CHUNKS, help=argparse.SUPPRESS)
    ap.add_argument("--work", type=int, default=CHUNK_WORK, help=argparse.SUPPRESS)
    ap.add_argument("--barrier", action="store_true", help=argparse.SUPPRESS)
    args = parse(ap, argv)
    if args.case:
        return case(args)
    log = lambda msg: print(msg, flush=True)  # noqa: E731
    if args.smoke:
        entry = measure(1, 20, 5_000, 0, log)
    else:
        entry = measure(args.pairs, CHUNKS, CHUNK_WORK, args.solver_cells, log)
    import dolfinx, gmsh, mpi4py, petsc4py  # noqa: F401,E401  (so that versions() names them)
    from fem_gouge import output
    entry.update(machine=machine(), versions=output.versions(), date=now(), smoke=args.smoke,
                 command=" ".join(sys.argv))
    write_results(entry, args.results, key=KEY)
    c = entry["ceiling"]
    log("ceiling (1 rank / 2 ranks, medians): "
        + ", ".join(f"{v} {s['ratio']:.2f}x" for v, s in c.items())
        + (f"; the solver at {entry['solver']['cells']:g} cells "
           f"{entry['solver']['s_per_step']['ratio']:.2f}x"
           f" ({entry['solver_ratio_over_ceiling']:.2f} of the barrier ceiling)"
           if "solver" in entry else "") + f"; wrote {args.results}")
    return 0


if __name__ == "__main__":
    sys.exit(run(main))
