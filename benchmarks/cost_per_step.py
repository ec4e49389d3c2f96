"""Cost of one time step of the 1-D band against the number of cells (issue 4).

    .venv/bin/python benchmarks/cost_per_step.py              # 1e3 .. 1e5 cells, 3 repeats
    .venv/bin/python benchmarks/cost_per_step.py --smoke      # 1e3 and 3e3 cells, 1 repeat

The disorder-limited band on uniform meshes (h_min = h_max = 2 L / N) takes STEPS fixed BDF2
steps of strain DT_STRAIN from t = 0 (the elastic loading: Newton converges in 1-2 iterations)
with runner.simulate; the wall time of the solve (median of --repeats), divided by the steps and
by the Newton iterations, is fitted by a power law in N.  Writes results.json["cost_per_step"]
(or --results; read-modify-write of that key only) and cost_per_step.png beside it; a case
whose run stops ends the script with status 1 and the results file as it was.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from fem_gouge import output, runner, scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (CaseFailed, check_injected, machine, now, options, parse, run,  # noqa: E402
                    write_results)

CELLS = (1000, 3000, 10000, 30000, 100000)
SMOKE_CELLS = (1000, 3000)
STEPS = 30
DT_STRAIN = 1e-3


def measure(n_cells: int, repeats: int) -> dict:
    h = 2.0 / n_cells
    scn = scenario.load("disorder-limited").with_options(
        h_min=h, h_max=h, fixed_dt=True, integrator="bdf2", dt_initial_strain=DT_STRAIN,
        end_strain=STEPS * DT_STRAIN, profiles=(), output_strains=(), plots=False)
    check_injected(f"{n_cells} cells")
    runner.build_problem(scn)                            # warm-up (JIT cache, gmsh)
    setups, solves = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        problem = runner.build_problem(scn)
        t1 = time.perf_counter()
        try:
            _, stepper = runner.simulate(scn, problem=problem)
        except runner.SolverError as exc:
            raise CaseFailed(f"{n_cells} cells: {exc}") from exc
        solves.append(time.perf_counter() - t1)
        setups.append(t1 - t0)
    st = stepper.state
    solve = statistics.median(solves)
    return dict(cells=problem.stats()["cells"], dofs=problem.stats()["dofs"], steps=st.steps,
                newton_its=st.newton_its, setup_s=statistics.median(setups), solve_s=solve,
                ms_per_step=1e3 * solve / st.steps, ms_per_newton_it=1e3 * solve / st.newton_its)


def main(argv=None) -> int:
    ap = options(argparse.ArgumentParser(description=__doc__.split("\n")[0]),
                 smoke=f"{' and '.join(map(str, SMOKE_CELLS))} cells, 1 repeat")
    ap.add_argument("--cells", type=int, nargs="+")
    ap.add_argument("--repeats", type=int, default=3)
    args = parse(ap, argv)
    if args.smoke:
        args.cells, args.repeats = args.cells or list(SMOKE_CELLS), 1
    args.cells = args.cells or list(CELLS)
    rows = []
    for n in args.cells:
        rows.append(measure(n, args.repeats))
        print(rows[-1], flush=True)
    n = np.array([r["cells"] for r in rows], float)
    t = np.array([r["ms_per_step"] for r in rows])
    slope = float(np.polyfit(np.log(n), np.log(t), 1)[0]) if len(n) >= 2 else float("nan")
    big = n >= 1e4
    slope_big = float(np.polyfit(np.log(n[big]), np.log(t[big]), 1)[0]) if big.sum() >= 2 \
        else None
    entry = dict(rows=rows, fit_exponent_all=float(slope), fit_exponent_from_1e4=slope_big,
                 steps=STEPS, dt_strain=DT_STRAIN, repeats=args.repeats,
                 machine=machine(ranks=1), versions=output.versions(), date=now(),
                 smoke=args.smoke)
    write_results(entry, args.results, key="cost_per_step")
    plot(rows, slope, args.results.with_name("cost_per_step.png"))
    print(f"exponent {slope:.2f} (from 1e4 cells: {slope_big}); wrote {args.results}")
    return 0


def plot(rows: list, slope: float, path: Path):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    n = np.array([r["cells"] for r in rows], float)
    t = np.array([r["ms_per_step"] for r in rows])
    fig = Figure(figsize=(6, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.loglog(n, t, "o-", label="ms per step")
    ax.loglog(n, [r["ms_per_newton_it"] for r in rows], "s--", label="ms per Newton iteration")
    ax.loglog(n, t[-1] * n / n[-1], ":", color="gray", label="linear in N")
    ax.set_xlabel("cells")
    ax.set_ylabel("wall time (ms)")
    ax.set_title(f"1-D band, fixed BDF2 steps (exponent {slope:.2f})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(run(main))
