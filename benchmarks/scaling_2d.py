"""Size and parallel scaling of one implicit step on the 2-D layer (issue 5).

    .venv/bin/python benchmarks/scaling_2d.py                 # all cases, ~30 min on 2 cores
    .venv/bin/python benchmarks/scaling_2d.py --quick         # 1e4 and 3e4 cells only
    .venv/bin/python benchmarks/scaling_2d.py --only 1e6      # re-measure one size, keep the rest
    .venv/bin/python benchmarks/scaling_2d.py --plot-only     # redraw scaling_2d.png
    .venv/bin/python benchmarks/scaling_2d.py --table         # the Markdown table of docs/layer.md
    .venv/bin/python benchmarks/scaling_2d.py --smoke --results /tmp/r.json   # 1e4 cells, Krylov,
                                                              # 2 steps x 2 repeats (~15 s)

The driver runs each case in its own `mpirun -n R` process (R = 1, 2) and writes, under the key
"scaling_2d" of benchmarks/results.json (or --results; read-modify-write: other keys are kept)
once every case has succeeded (a failed case: exit status 1 and the file as it was), per case: the
cells, unknowns, wall time per step (median over the steps of all repeats), Newton iterations per
step, Krylov iterations per Newton iteration, peak resident memory (max and sum over ranks) and
the setup time, the fraction of the step time spent assembling (residual and Jacobian
callbacks; the rest is the linear solves, the line search checks and accept()) and the 1-minute
load average at the end of the case (it includes the case's own R processes: a load well above
R means other jobs shared the cores); plus machine info, versions and date.  Plot: benchmarks/scaling_2d.png.

The state.  Steps from the initial state are elastic (one cheap Newton iteration each), which
says nothing about the solver.  So a 1-D band (scenario layer-2d, same y grading) is first run
to STRAIN_START, just past the stress peak, where the band localises and both the stiff chi
source and the diffusion are active; its chi(y), a(y) and s are extruded onto the 2-D mesh, and
each repeat takes N fixed backward Euler steps of the 1-D run's last step size from there
(BandProblem.set_state: the same starting state, and what depends on it, for every repeat).
The 1-D states are computed once per invocation, in a temporary directory removed at the end:
nothing is reused from an earlier invocation (whose code or options may have differed).  The
meshes are structured triangle layers [0, 0.5] x [-1, 1] of uniform cell size h (nx = W/h), so
the cell count is 2 W 2L / h^2.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import (CaseFailed, check_injected, machine, mpirun, options,  # noqa: E402
                    parse, read_results, run, write_results)

PLOT_NAME = "scaling_2d.png"
KEY = "scaling_2d"
SCENARIO = "layer-2d"
W, L = 0.5, 1.0
STRAIN_START = 0.18
TARGET_CELLS = (1e4, 3e4, 1e5, 3e5, 1e6)
LU_MAX_CELLS = 1e5          # direct LU beyond this takes minutes per step and GBs
SMOKE = dict(cells=1e4, solvers=("krylov",), steps=2, repeats=2)


def mesh_size(cells: float) -> tuple[float, int]:
    """(h, nx) of the structured uniform layer with about `cells` triangles."""
    h = float(np.sqrt(2 * W * 2 * L / cells))
    nx = max(1, int(round(W / h)))
    h = 2 * L / round(2 * L / h)
    return h, nx


# --- one case, run under mpirun ---------------------------------------------------------------
def band_state(path: Path, h: float):
    """Run the 1-D band to STRAIN_START (every rank alone; identical results) and save
    y, chi, a, s and the last step size."""
    from mpi4py import MPI
    from fem_gouge import scenario
    from fem_gouge.band import BandProblem
    from fem_gouge.stepping import AdaptiveStepper
    scn = scenario.load(SCENARIO).with_options(h_min=h, h_max=h, end_strain=STRAIN_START,
                                               perturbation="none")
    prob = BandProblem(dataclasses.replace(scn, kind="band"), comm=MPI.COMM_SELF)
    st = AdaptiveStepper(prob, scn.stepper_options())
    dts = []
    st.run(STRAIN_START / scn.loading.gdot, on_step=lambda info: dts.append(info.dt))
    p = prob.profile()
    np.savez(path, y=p["y"], chi=p["chi"], a=p["a"], s=prob.stress, dt=dts[-1])


def extruded_state(prob, state) -> np.ndarray:
    """The 1-D band's chi(y) and a(y) at the locally owned nodes of prob, in the layout of
    BandProblem.set_state: per owned node its components (chi, a) interleaved."""
    from fem_gouge import compat
    from fem_gouge import mesh as mesh_mod
    V, bs = prob.forms.V, prob.bs
    owned = compat.owned_nodes(V)
    y = compat.dof_coordinates(V)[:owned, mesh_mod.y_axis(prob.mesh)]
    fields = np.empty(owned * bs)
    for k, name in enumerate(("chi", "a")[:bs]):
        fields[k::bs] = np.interp(y, state["y"], state[name])
    return fields


def run_case(args):
    """One (cells, ranks, solver) case: repeats x steps from the extruded band state."""
    from mpi4py import MPI
    from fem_gouge import scenario
    from fem_gouge import compat
    from fem_gouge import mesh as mesh_mod
    from fem_gouge.band import BandProblem
    comm = MPI.COMM_WORLD
    h, nx = mesh_size(args.cells)
    state = np.load(args.state)
    scn = scenario.load(SCENARIO).with_options(
        h_min=h, h_max=h, W=W, nx=nx, linear_solver=args.solver, perturbation="none")
    t0 = time.perf_counter()
    mesh = mesh_mod.layer_mesh(comm, W, L, h, h, scn.mesh.fine_width, nx, "triangle")
    prob = BandProblem(scn, comm=comm, mesh=mesh)
    fields0 = extruded_state(prob, state)
    s0 = float(state["s"])
    dt = float(state["dt"])
    label = f"{args.cells:g} cells {args.solver} {comm.size} rank{'s' if comm.size > 1 else ''}"
    setup = time.perf_counter() - t0
    callback_s = [0.0]       # time in the residual/Jacobian callbacks: assembly and copies
    sol = prob.solver

    def timed(f):
        def wrapper(*a):
            t = time.perf_counter()
            f(*a)
            callback_s[0] += time.perf_counter() - t
        return wrapper
    sol.snes.setFunction(timed(sol.residual), sol.r)
    sol.snes.setJacobian(timed(sol.jacobian), sol.M, sol.M)
    times, newton, krylov = [], [], []
    for rep in range(args.repeats):
        prob.set_state(fields0, s0)
        t = 0.0
        for step in range(args.steps):
            its0, lin0 = prob.solver.total_its, prob.solver.total_linear
            comm.barrier()
            t1 = time.perf_counter()
            ok, its, why = prob.try_step(t, dt)
            if not ok:
                raise RuntimeError(f"{label}: repeat {rep + 1}, step {step + 1} failed: {why}")
            if rep == args.repeats - 1 and step == args.steps - 1:
                check_injected(label)
            prob.accept(dt)
            comm.barrier()
            times.append(time.perf_counter() - t1)
            t += dt
            n_its = prob.solver.total_its - its0
            newton.append(n_its)
            krylov.append((prob.solver.total_linear - lin0) / max(n_its, 1))
    rss_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    rss = comm.gather(rss_kb / 1024.0, root=0)
    if comm.rank == 0:
        out = dict(cells=compat.num_cells_global(mesh), unknowns=prob.solver.N, h=h, nx=nx,
                   ranks=comm.size, solver=args.solver, steps=args.steps, repeats=args.repeats,
                   dt=dt, step_times_s=times, median_step_s=float(np.median(times)),
                   min_step_s=float(np.min(times)),
                   newton_per_step=float(np.mean(newton)),
                   krylov_per_newton=float(np.mean(krylov)),
                   peak_rss_mb_max=float(max(rss)), peak_rss_mb_sum=float(sum(rss)),
                   setup_s=setup, assembly_fraction=callback_s[0] / sum(times),
                   load_average_1min=os.getloadavg()[0],
                   date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
        Path(args.case_out).write_text(json.dumps(out))


# --- the driver ---------------------------------------------------------------------------------
def drive(args):
    with tempfile.TemporaryDirectory(prefix="fem_gouge_scaling_2d_") as work:
        entry = _drive(args, Path(work))       # band states and case files of this invocation
    write_results(entry, args.results, key=KEY)
    plot(entry, args.results.with_name(PLOT_NAME))
    print(f"wrote {args.results} and {args.results.with_name(PLOT_NAME)}", flush=True)


def _drive(args, work: Path) -> dict:
    """Every case; CaseFailed at the first that fails (nothing is written then)."""
    sizes = TARGET_CELLS[:2] if args.quick else TARGET_CELLS
    kept = []
    if args.smoke:
        sizes = [SMOKE["cells"]]
    elif args.only:
        sizes = [float(c) for c in args.only.split(",")]
        old = read_results(args.results).get(KEY, {})
        kept = [c for c in old.get("cases", [])
                if "error" not in c
                and not any(abs(c.get("cells", c.get("target_cells", 0)) / n - 1) < 0.1
                            for n in sizes)]
    import dolfinx, petsc4py  # noqa: F401,E401  (loaded, so that versions() reports them)
    from fem_gouge import output
    entry = dict(machine=machine(), versions=output.versions(),
                 date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), scenario=SCENARIO, strain_start=STRAIN_START,
                 mesh=f"structured uniform triangles on [0, {W}] x [-{L}, {L}]", cases=kept)
    for cells in sizes:
        h, _ = mesh_size(cells)
        state = work / f"band_h{h:.6g}.npz"
        band_state(state, h)
        big = cells >= 5e5
        steps, repeats = (args.big_steps, 1) if big else (4, 3)
        solvers = ["krylov"] + (["lu"] if cells <= LU_MAX_CELLS else [])
        if args.smoke:
            steps, repeats, solvers = SMOKE["steps"], SMOKE["repeats"], list(SMOKE["solvers"])
        for solver in solvers:
            for ranks in (1, 2):
                out = work / f"case_{int(cells)}_{solver}_{ranks}.json"
                t = time.perf_counter()
                proc = mpirun(ranks, __file__, "--case", "--cells", cells, "--solver", solver,
                              "--state", state, "--steps", steps, "--repeats", repeats,
                              "--case-out", out)
                if proc.returncode != 0:
                    raise CaseFailed(f"{cells:g} cells {solver} on {ranks} rank(s): mpirun "
                                     f"exited with {proc.returncode}:\n{proc.stderr[-3000:]}")
                res = json.loads(out.read_text())
                entry["cases"].append(res)
                print(f"{res['cells']:>8d} cells {solver:6s} np={ranks}: "
                      f"{res['median_step_s']:.3f} s/step, {res['newton_per_step']:.1f} Newton, "
                      f"{res['krylov_per_newton']:.1f} lin/Newton, "
                      f"{res['peak_rss_mb_max']:.0f} MB/rank ({time.perf_counter() - t:.0f} s)",
                      flush=True)
    entry["summary"] = summarise(entry["cases"])
    entry["smoke"] = args.smoke
    return entry


def summarise(cases: list) -> dict:
    """Parallel speed-up (1 rank / 2 ranks) per size and solver, from the median and from the
    fastest step (the least disturbed by other jobs on a shared machine), and the growth of the
    Krylov iterations with size."""
    ok = [c for c in cases if "error" not in c]
    speedup, speedup_min = {}, {}
    for c in ok:
        if c["ranks"] != 2:
            continue
        one = next((d for d in ok if d["ranks"] == 1 and d["solver"] == c["solver"]
                    and d["cells"] == c["cells"]), None)
        if one:
            speedup[f"{c['solver']} {c['cells']}"] = one["median_step_s"] / c["median_step_s"]
            speedup_min[f"{c['solver']} {c['cells']}"] = min(one["step_times_s"]) \
                / min(c["step_times_s"])
    kry = sorted((c["cells"], c["krylov_per_newton"]) for c in ok
                 if c["solver"] == "krylov" and c["ranks"] == 1)
    return dict(speedup_2_over_1=speedup, speedup_2_over_1_min_step=speedup_min,
                krylov_per_newton_vs_cells=kry)


def table(entry: dict) -> str:
    """The measured cases as a Markdown table (docs/layer.md)."""
    ok = sorted((c for c in entry["cases"] if "error" not in c),
                key=lambda c: (c["cells"], c["solver"], c["ranks"]))
    lines = ["| cells | unknowns | solver | ranks | s/step (median) | s/step (min) | speed-up 2/1 "
             "(median; min) | Newton/step | Krylov/Newton | assembly % | peak MB/rank | load avg |",
             "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    summary = summarise(entry["cases"])
    speedup, speedup_min = summary["speedup_2_over_1"], summary["speedup_2_over_1_min_step"]
    for c in ok:
        key = f"{c['solver']} {c['cells']}"
        sp = f"{speedup[key]:.2f}" if c["ranks"] == 2 and key in speedup else ""
        if c["ranks"] == 2 and key in speedup_min:
            sp += f"; {speedup_min[key]:.2f}"
        fastest = min(c["step_times_s"])
        lines.append(f"| {c['cells']:,} | {c['unknowns']:,} | {c['solver']} | {c['ranks']} | "
                     f"{c['median_step_s']:.3g} | {fastest:.3g} | {sp} | "
                     f"{c['newton_per_step']:.2g} | {c['krylov_per_newton']:.2g} | "
                     f"{100 * c.get('assembly_fraction', float('nan')):.0f} | "
                     f"{c['peak_rss_mb_max']:.0f} | {c.get('load_average_1min', float('nan')):.1f} |")
    return "\n".join(lines)


def plot(entry: dict, path: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ok = [c for c in entry["cases"] if "error" not in c]
    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(13, 4))
    for solver, marker in (("krylov", "o"), ("lu", "s")):
        for ranks, ls in ((1, "-"), (2, "--")):
            cs = sorted((c for c in ok if c["solver"] == solver and c["ranks"] == ranks),
                        key=lambda c: c["cells"])
            if not cs:
                continue
            n = [c["cells"] for c in cs]
            lab = f"{solver}, {ranks} rank{'s' if ranks > 1 else ''}"
            ax1.loglog(n, [c["median_step_s"] for c in cs], marker=marker, ls=ls, label=lab)
            if solver == "krylov":
                ax2.semilogx(n, [c["krylov_per_newton"] for c in cs], marker=marker, ls=ls,
                             label=lab)
            ax3.loglog(n, [c["peak_rss_mb_max"] for c in cs], marker=marker, ls=ls, label=lab)
    ax1.set(xlabel="cells", ylabel="wall time per step (s)", title="time per step (median)")
    ax2.set(xlabel="cells", ylabel="Krylov iterations / Newton iteration", title="Krylov",
            ylim=(0, None))
    ax3.set(xlabel="cells", ylabel="peak RSS per rank (MB)", title="memory")
    for ax in (ax1, ax2, ax3):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"2-D layer, one implicit step past the stress peak "
                 f"({entry['machine']['nproc']} x {entry['machine']['cpu']})", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    ap = options(argparse.ArgumentParser(description=__doc__.split("\n")[0]),
                 smoke=f"{SMOKE['cells']:g} cells, {', '.join(SMOKE['solvers'])}, 1 and 2 ranks, "
                       f"{SMOKE['steps']} steps x {SMOKE['repeats']} repeats")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", help="comma-separated cell counts to re-measure")
    ap.add_argument("--big-steps", type=int, default=3, help="steps of the 1e6-cell cases")
    ap.add_argument("--plot-only", action="store_true")
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--case", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--cells", type=float)
    ap.add_argument("--solver", default="krylov")
    ap.add_argument("--state")
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--case-out", help=argparse.SUPPRESS)
    args = parse(ap, argv)
    if args.case:
        run_case(args)
    elif args.table:
        print(table(read_results(args.results)[KEY]))
    elif args.plot_only:
        plot(read_results(args.results)[KEY], args.results.with_name(PLOT_NAME))
    else:
        drive(args)
    return 0


if __name__ == "__main__":
    sys.exit(run(main))
