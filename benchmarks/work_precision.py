"""Work-precision study of fem_gouge against the independent FV reference (GitHub issue 4).

    .venv/bin/python benchmarks/work_precision.py            # full ladder, 3 repeats (~3 min)
    .venv/bin/python benchmarks/work_precision.py --quick    # small ladder, 1 repeat
    .venv/bin/python benchmarks/work_precision.py --smoke    # one setting of each kind (~15 s)

For the disorder-limited and the diffusion-limited band (with breakage, kappa0 = 0.1, to strain
0.5) it runs

* fem_gouge (runner.simulate) over a ladder of meshes (h_min, h_max) and time tolerances rtol
  with the default integrator (variable-order NDF), and on the default mesh with the other
  integrators (variable-order BDF, BDF orders 1-2, backward Euler: OTHER_INTEGRATORS);
* the scenarios' defaults as they stand in fem_gouge/scenarios/*.toml ("default" rows);
* the FV reference (fem_gouge.verification.reference, SciPy BDF) over its own ladder of n_cells
  and rtol;
* the "truth": the FV reference at TRUTH = (n_cells, rtol), whose own error is estimated from
  TRUTH_CHECK runs (coarser cells and looser rtol, Richardson extrapolation in n);
* Richardson extrapolation of fem_gouge itself in time: fixed-step BDF2 at dt, dt/2, dt/4 on one
  mesh, the observed order and the extrapolated values against the truth;
* the whole-process peak memory (ru_maxrss) of the default disorder-limited run with all its
  output files, in a fresh process (fem-gouge run).

Errors (each solver at its own output points; the truth is interpolated linearly on its 5001
output strains):
    err_s     = max_i |s(gamma_i) - s_truth(gamma_i)| / max_gamma s_truth   (over all steps i)
    err_a@g   = |a_center(g) / a_center_truth(g) - 1|,  g = 0.2, 0.3, 0.5   (same for chi_center)
    err_bw    = |band_width(0.3) / band_width_truth(0.3) - 1|
The FEM lands exactly on g (milestones); the FV values are those of solve_ivp's dense output.

Wall times are medians over --repeats runs.  FEM: "solve" is runner.simulate alone; "setup" is
runner.build_problem (gmsh mesh, forms loaded from the FFCx/JIT cache, matrices, SNES); a
warm-up build before the timed runs keeps the first-ever JIT compilation out of both.  FV:
"solve" is solve_ivp alone (ReferenceResult.wall_time), "total" the whole solve_reference call.

Writes benchmarks/results.json (or --results; key "work_precision" only, other keys are kept)
and work_precision.png beside it (error against wall time, both solvers on the same axes) once
the whole study has run: a failed case (a FEM run that stops, an FV run or the truth that does
not succeed, a Richardson run) ends the script with status 1 and the results file as it was.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from fem_gouge import output, runner, scenario
from fem_gouge.verification import reference

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (CaseFailed, check_injected, machine, now, options, parse,  # noqa: E402
                    read_results, run, write_results)

KEY = "work_precision"

SCENARIOS = ("disorder-limited", "diffusion-limited")
END_STRAIN = 0.5
CHECK_STRAINS = (0.2, 0.3, 0.5)
WIDTH_STRAIN = 0.3
ACCURACY = {"err_s": 1e-3, "err_a@0.3": 1e-2}   # the accuracy the default must reach
DEFAULT_MARGIN = 0.8     # the scenario defaults: the cheapest setting within 0.8 x ACCURACY

MESHES = [(3.2e-2, 0.32), (1.6e-2, 0.16), (8e-3, 8e-2), (2e-3, 2e-2)]
RTOLS = (5e-4, 4e-4, 3e-4, 2e-4, 1e-4, 3e-5, 1e-5)
OTHER_INTEGRATORS = [("bdf", (1.6e-2, 0.16), rt) for rt in (2e-4, 1e-4)] \
    + [("bdf2", (1.6e-2, 0.16), rt) for rt in (1e-4, 3e-5, 1e-5)] \
    + [("euler", (1.6e-2, 0.16), rt) for rt in (1e-4, 3e-5)]
REF_LADDER = [(n, rt) for n in (25, 50, 100, 200, 400)
              for rt in (1e-4, 1e-5, 3e-6, 1e-6, 3e-7, 1e-8)]
TRUTH = (1601, 1e-10)
TRUTH_CHECK = [(401, 1e-10), (801, 1e-10), (1601, 1e-9)]
RICHARDSON = dict(mesh=(1.6e-2, 0.16), dt_strain=(2e-4, 1e-4, 5e-5))

QUICK = dict(MESHES=[(1.6e-2, 0.16), (2e-3, 2e-2)], RTOLS=(2e-4, 3e-5),
             OTHER_INTEGRATORS=[("bdf2", (1.6e-2, 0.16), 3e-5)],
             REF_LADDER=[(50, 1e-5), (200, 1e-6)], TRUTH=(801, 1e-9), TRUTH_CHECK=[(401, 1e-9)],
             RICHARDSON=dict(mesh=(1.6e-2, 0.16), dt_strain=(2e-4, 1e-4, 5e-5)))
# (fixed BDF2 steps of 1e-3 and 5e-4 do not converge through the stress peak on 56 cells, 5e-4
# does on 32 cells)
# one setting of each kind, one repeat, one round head to head: that every part runs
SMOKE = dict(SCENARIOS=("disorder-limited",), MESHES=[(3.2e-2, 0.32)], RTOLS=(2e-4,),
             OTHER_INTEGRATORS=[("bdf2", (3.2e-2, 0.32), 1e-4)], REF_LADDER=[(100, 1e-5)],
             TRUTH=(201, 1e-8), TRUTH_CHECK=[(101, 1e-8)], HEAD_TO_HEAD_ROUNDS=1,
             RICHARDSON=dict(mesh=(3.2e-2, 0.32), dt_strain=(5e-4, 2.5e-4, 1.25e-4)))
HEAD_TO_HEAD_ROUNDS = 7


def base_scenario(name: str, **options):
    """The built-in scenario to END_STRAIN, landing on the check strains, no profiles or plots."""
    return scenario.load(name).with_options(end_strain=END_STRAIN, profiles=(),
                                            output_strains=CHECK_STRAINS, plots=False, **options)


# --- errors --------------------------------------------------------------------------------------
def errors(strain, stress, values: dict, truth) -> dict:
    """The error measures of the module docstring.  values[(name, g)] = value at strain g."""
    s_ref = np.interp(strain, truth.strain, truth.stress)
    out = {"err_s": float(np.max(np.abs(np.asarray(stress) - s_ref)) / np.max(truth.stress))}
    for (name, g), v in values.items():
        key = {"a_center": "err_a", "chi_center": "err_chi", "band_width": "err_bw"}[name]
        out[f"{key}@{g:g}"] = float(abs(v / truth.at(g, name) - 1.0))
    return out


def meets(row: dict, accuracy=ACCURACY, margin: float = 1.0) -> bool:
    """Within margin x the accuracy target in every measure."""
    return all(row[k] <= margin * v for k, v in accuracy.items())


def _wanted():
    return [(n, g) for g in CHECK_STRAINS for n in ("a_center", "chi_center")] \
        + [("band_width", WIDTH_STRAIN)]


# --- runs ----------------------------------------------------------------------------------------
def _fem_label(scn) -> str:
    return (f"{scn.name} fem {scn.solver.integrator} {scn.mesh.h_min:g}/{scn.mesh.h_max:g} "
            f"rtol={scn.solver.rtol:g}" + (f" fixed dt={scn.solver.dt_initial_strain:g}"
                                            if scn.solver.fixed_dt else ""))


def run_fem(scn, truth, repeats: int, keep_series: bool = False) -> dict:
    """fem_gouge on scn: medians of setup and solve time over `repeats`, counts, errors (and the
    last repeat's strain and stress series as lists, if keep_series)."""
    label = _fem_label(scn)
    check_injected(label)
    runner.build_problem(scn)                       # warm-up: JIT cache, gmsh
    setups, solves, cpus = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        problem = runner.build_problem(scn)
        t1, c1 = time.perf_counter(), time.process_time()
        try:
            series, stepper = runner.simulate(scn, problem=problem)
        except runner.SolverError as exc:
            raise CaseFailed(f"{label}: {exc}") from exc
        t2, c2 = time.perf_counter(), time.process_time()
        setups.append(t1 - t0)
        solves.append(t2 - t1)
        cpus.append(c2 - c1)
    st = stepper.state
    strain = series["strain"]
    values = {}
    for name, g in _wanted():
        i = int(np.argmin(np.abs(strain - g)))
        if not np.isclose(strain[i], g, rtol=1e-9):
            raise RuntimeError(f"strain {g} is not an output strain of the run")
        values[(name, g)] = float(series[name][i])
    row = dict(solver="fem_gouge", integrator=scn.solver.integrator, rtol=scn.solver.rtol,
               h_min=scn.mesh.h_min, h_max=scn.mesh.h_max, cells=problem.stats()["cells"],
               fixed_dt=scn.solver.fixed_dt, dt_strain=scn.solver.dt_initial_strain,
               setup_s=statistics.median(setups), solve_s=statistics.median(solves),
               solve_runs_s=solves, solve_cpu_s=statistics.median(cpus), steps=st.steps, rejected=st.rejected,
               newton_its=st.newton_its, newton_failures=st.newton_failures,
               ms_per_step=1e3 * statistics.median(solves) / max(st.steps, 1),
               peak_stress=float(series["stress"].max()))
    row["total_s"] = row["setup_s"] + row["solve_s"]
    row.update({f"{n}@{g:g}": v for (n, g), v in values.items()})
    if truth is not None:
        row.update(errors(strain, series["stress"], values, truth))
    if keep_series:
        row["series"] = {c: series[c].tolist() for c in ("strain", "stress")}
    return row


def solve_fv(scn, n, rtol, profile=False):
    return reference.solve_reference(scn, n_cells=n, rtol=rtol, atol=rtol * 1e-2,
                                     strains=np.linspace(0.0, END_STRAIN, 5001 if profile else 501),
                                     profile_strains=())


def solve_fv_checked(scn, n, rtol, profile=False):
    """solve_fv, CaseFailed if the reference does not succeed."""
    label = f"{scn.name} fv n={n} rtol={rtol:g}"
    check_injected(label)
    r = solve_fv(scn, n, rtol, profile=profile)
    if not r.success:
        raise CaseFailed(f"{label}: {r.message}")
    return r


def run_fv(scn, n, rtol, truth, repeats: int) -> dict:
    solves, totals, cpus = [], [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        r = solve_fv_checked(scn, n, rtol)
        totals.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        solves.append(r.wall_time)
    values = {(name, g): r.at(g, name) for name, g in _wanted()}
    row = dict(solver="fv_reference", n_cells=n, rtol=rtol, atol=rtol * 1e-2,
               solve_s=statistics.median(solves), total_s=statistics.median(totals),
               solve_runs_s=solves, total_cpu_s=statistics.median(cpus), nfev=r.nfev, njev=r.njev, nlu=r.nlu,
               peak_stress=float(r.stress.max()))
    row.update({f"{k}@{g:g}": v for (k, g), v in values.items()})
    row.update(errors(r.strain, r.stress, values, truth))
    return row


def truth_and_check(scn, log) -> tuple:
    """The truth and its own error: Richardson in n (order 2) from the TRUTH_CHECK runs at the
    truth's rtol, and the change from the looser-rtol run."""
    n_t, rt_t = TRUTH
    truth = solve_fv_checked(scn, n_t, rt_t, profile=True)
    log(f"  truth FV n={n_t} rtol={rt_t:g}: {truth.wall_time:.1f} s, {truth.message}")
    check, same_rtol = {}, {}
    for n, rt in TRUTH_CHECK:
        r = solve_fv_checked(scn, n, rt, profile=True)
        values = {(name, g): r.at(g, name) for name, g in _wanted()}
        check[f"n={n} rtol={rt:g}"] = dict(wall_s=r.wall_time,
                                           **errors(r.strain, r.stress, values, truth))
        if rt == rt_t:
            same_rtol[n] = r
    report = {"n_cells": n_t, "rtol": rt_t, "atol": rt_t * 1e-2, "solve_s": truth.wall_time,
              "peak_stress": float(truth.stress.max()), "against_truth": check}
    if len(same_rtol) >= 2:
        # three resolutions n, ~2n, ~4n at the truth's rtol (401, 801, 1601: ratio 2 to 0.1 %)
        runs = [same_rtol[n] for n in sorted(same_rtol)[-2:]] + [truth]
        orders, est = {}, {}
        for name, g in [("a_center", 0.3), ("chi_center", 0.3), ("band_width", 0.3)]:
            v = [r.at(g, name) for r in runs]
            orders[f"{name}@{g:g}"] = float(reference.observed_order(*v))
            _, corr = reference.richardson(v[1], v[2], order=2.0)
            est[f"{name}@{g:g}"] = float(abs(corr / v[2]))
        report["observed_order_in_n"] = orders
        report["richardson_rel_error_estimate"] = est
    return truth, report


def richardson_fem(name, truth, log) -> dict:
    """Fixed-step BDF2 at dt, dt/2, dt/4: observed order in time and the extrapolated values
    (order 2) against the FV truth."""
    h_min, h_max = RICHARDSON["mesh"]
    runs = []
    for d in RICHARDSON["dt_strain"]:
        scn = base_scenario(name, h_min=h_min, h_max=h_max, fixed_dt=True,
                            dt_initial_strain=d, rtol=1e-6, integrator="bdf2")
        runs.append(run_fem(scn, truth, repeats=1))
    out = {"mesh": [h_min, h_max], "dt_strain": list(RICHARDSON["dt_strain"]),
           "runs": [{k: r[k] for k in ("solve_s", "steps", "err_s", "err_a@0.3")} for r in runs]}
    for key in ("a_center@0.3", "a_center@0.5", "band_width@0.3", "peak_stress"):
        v = [r[key] for r in runs]
        order = float(reference.observed_order(*v))
        extrap, corr = reference.richardson(v[1], v[2], order=2.0)
        quantity, g = (key.split("@") + [None])[:2]
        ref_v = float(truth.stress.max()) if g is None else truth.at(float(g), quantity)
        out[key] = dict(values=v, observed_order=order, extrapolated=float(extrap),
                        finest_rel_err_vs_truth=abs(v[2] / ref_v - 1),
                        extrapolated_rel_err_vs_truth=abs(float(extrap) / ref_v - 1))
    return out


def default_memory(name="disorder-limited") -> dict:
    """Peak resident memory of a whole `runner.run` process of the default scenario, with its
    output files.  VmHWM (/proc/self/status) is the process's own high-water mark; ru_maxrss is
    also reported, but Linux carries the parent's peak across fork + exec into it, so from this
    (large) benchmark process it shows the benchmark's size, not the run's."""
    code = ("import resource, sys, tempfile; from fem_gouge import runner; "
            "d = tempfile.mkdtemp(); runner.run(sys.argv[1], out=d + '/run', quiet=True); "
            "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]; "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, hwm.split()[1])")
    check_injected(f"{name} memory")
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code, name], capture_output=True, text=True)
    if out.returncode != 0:
        raise CaseFailed(f"{name} memory: the run exited with {out.returncode}:\n"
                         f"{out.stderr[-2000:]}")
    maxrss, hwm = (int(v) / 1024 for v in out.stdout.split()[-2:])
    return dict(scenario=name, with_outputs=True, wall_s=time.perf_counter() - t0,
                VmHWM_MB=hwm, ru_maxrss_MB=maxrss)


# --- the study -----------------------------------------------------------------------------------
def cheapest(rows, solver, time_key, margin: float = 1.0):
    ok = [r for r in rows if r.get("solver") == solver and "err_s" in r and meets(r, margin=margin)
          and not r.get("default")]
    return min(ok, key=lambda r: r[time_key]) if ok else None


def study(names, repeats, log) -> dict:
    result = {"definitions": {
        "err_s": "max over the solver's output strains of |s - s_truth| / max s_truth",
        "err_a@g, err_chi@g": "|value(g) / value_truth(g) - 1| of a, chi at y = 0",
        "err_bw@0.3": "|band_width(0.3) / band_width_truth(0.3) - 1|, full width at half "
                      "maximum of gdot_pl",
        "fem solve_s": "runner.simulate only (median)", "fem setup_s": "runner.build_problem: "
        "gmsh mesh, forms from the JIT cache, matrices, SNES (median; first JIT compile excluded)",
        "fv solve_s": "solve_ivp only (median)", "fv total_s": "whole solve_reference (median)",
        "accuracy target": ACCURACY, "repeats": repeats}, "scenarios": {}}
    for name in names:
        log(f"{name}:")
        scn0 = base_scenario(name)
        truth, truth_report = truth_and_check(scn0, log)
        rows = []
        default = run_fem(scn0, truth, repeats)
        default["default"] = True
        rows.append(default)
        log(f"  default: {_fmt(default)}")
        for (h_min, h_max) in MESHES:
            for rt in RTOLS:
                rows.append(run_fem(base_scenario(name, h_min=h_min, h_max=h_max, rtol=rt),
                                    truth, repeats))
                log(f"  {rows[-1]['integrator']} {_fmt(rows[-1])}")
        for integrator, (h_min, h_max), rt in OTHER_INTEGRATORS:
            rows.append(run_fem(base_scenario(name, h_min=h_min, h_max=h_max, rtol=rt,
                                              integrator=integrator), truth, repeats))
            log(f"  {integrator} {_fmt(rows[-1])}")
        for n, rt in REF_LADDER:
            rows.append(run_fv(scn0, n, rt, truth, repeats))
            log(f"  fv n={n} rtol={rt:g}: {rows[-1].get('solve_s', 0):.2f} s "
                f"err_s {rows[-1].get('err_s', float('nan')):.1e} "
                f"err_a {rows[-1].get('err_a@0.3', float('nan')):.1e}")
        rich = richardson_fem(name, truth, log)
        fem_best = cheapest(rows, "fem_gouge", "total_s")
        fem_margin = cheapest(rows, "fem_gouge", "total_s", margin=DEFAULT_MARGIN)
        fv_best = cheapest(rows, "fv_reference", "total_s")
        comparison = {"fem_cheapest": _brief(fem_best), "margin": DEFAULT_MARGIN,
                      "fem_cheapest_within_margin": _brief(fem_margin),
                      "fv_cheapest": _brief(fv_best),
                      "default_meets_accuracy": meets(default)}
        if fv_best:
            h2h = comparison["head_to_head"] = head_to_head(scn0, fv_best, truth, log)
            comparison["default_solve_over_fv_solve"] = default["solve_s"] / fv_best["solve_s"]
            comparison["default_total_over_fv_total"] = default["total_s"] / fv_best["total_s"]
            comparison["target_met (<= 1/3)"] = bool(
                meets(default) and h2h["fem_over_fv_wall"] <= 1 / 3
                and comparison["default_total_over_fv_total"] <= 1 / 3)
        result["scenarios"][name] = {"truth": truth_report, "runs": rows,
                                     "richardson_fem_time": rich, "equal_accuracy": comparison}
        log(f"  equal accuracy: {comparison}")
    result["default_memory"] = default_memory()
    log(f"memory: {result['default_memory']}")
    return result


def head_to_head(scn, fv_best, truth, log, rounds: int | None = None) -> dict:
    """The default FEM run and the cheapest FV setting that meets the accuracy, timed in
    alternation (rounds x each), so that a varying load on a shared machine hits both alike.
    Wall and CPU (process) time of the whole call: FEM build + simulate, FV solve_reference."""
    rounds = rounds or HEAD_TO_HEAD_ROUNDS
    fem, fv = {"wall": [], "cpu": []}, {"wall": [], "cpu": []}
    for _ in range(rounds):
        for acc, call in ((fem, lambda: runner.simulate(scn, problem=runner.build_problem(scn))),
                          (fv, lambda: solve_fv(scn, fv_best["n_cells"], fv_best["rtol"]))):
            t0, c0 = time.perf_counter(), time.process_time()
            call()
            acc["wall"].append(time.perf_counter() - t0)
            acc["cpu"].append(time.process_time() - c0)
    out = {"rounds": rounds, "fv_setting": [fv_best["n_cells"], fv_best["rtol"]]}
    for k in ("wall", "cpu"):
        out[f"fem_{k}_s"] = statistics.median(fem[k])
        out[f"fv_{k}_s"] = statistics.median(fv[k])
        out[f"fem_over_fv_{k}"] = out[f"fem_{k}_s"] / out[f"fv_{k}_s"]
    log(f"  head to head: {out}")
    return out


def _brief(r):
    if r is None:
        return None
    keys = ("solver", "integrator", "rtol", "h_min", "h_max", "cells", "n_cells", "solve_s",
            "total_s", "steps", "err_s", "err_a@0.3")
    return {k: r[k] for k in keys if k in r}


def _fmt(r) -> str:
    return (f"h={r['h_min']:g}/{r['h_max']:g} ({r['cells']} cells) rtol={r['rtol']:g}: "
            f"solve {r['solve_s']:.2f} s setup {r['setup_s']:.2f} s, {r['steps']} steps "
            f"({r['rejected']} rej, {r['newton_its']} its), err_s {r['err_s']:.1e} "
            f"err_a {r['err_a@0.3']:.1e}")


def plot(result: dict, path: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = list(result["scenarios"])
    fig, axes = plt.subplots(2, len(names), figsize=(6 * len(names), 9), squeeze=False)
    for j, name in enumerate(names):
        rows = [r for r in result["scenarios"][name]["runs"] if "err_s" in r]
        for i, key in enumerate(("err_s", "err_a@0.3")):
            ax = axes[i, j]
            groups = {}
            for r in rows:
                if r["solver"] == "fv_reference":
                    label = f"FV reference (SciPy BDF), n={r['n_cells']}"
                elif r.get("default"):
                    label = "fem_gouge default"
                else:
                    label = f"fem_gouge {r['integrator']}, {r['cells']} cells"
                groups.setdefault(label, []).append(r)
            for label, rs in groups.items():
                rs = sorted(rs, key=lambda r: r["solve_s"])
                x = [r["solve_s"] for r in rs]
                y = [max(r[key], 1e-16) for r in rs]
                style = dict(marker="s", ls="--") if label.startswith("FV") else \
                    dict(marker="*", ms=14, ls="none", color="k") if "default" in label else \
                    dict(marker={"ndf": "o", "bdf": "D", "bdf2": "v"}.get(rs[0].get("integrator"), "^"),
                         ls="-")
                ax.loglog(x, y, label=label, **style)
            ax.axhline(ACCURACY.get(key, 1e-2), color="gray", lw=0.8, ls=":")
            ax.set_xlabel("wall time of the solve (s), median")
            ax.set_ylabel({"err_s": "max |s - s_ref| / max s_ref",
                           "err_a@0.3": "|a_center / a_ref - 1| at strain 0.3"}[key])
            ax.set_title(name)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown_tables(result: dict) -> str:
    """The tables of benchmarks/README.md from a results.json["work_precision"] entry."""
    lines = []
    e = lambda v: f"{v:.1e}"
    for name, sc in result["scenarios"].items():
        lines += [f"#### {name}", "",
                  "| solver | mesh / cells | rtol | solve s | setup s | steps | rejected | Newton "
                  "| err_s | err_a@0.2 | err_a@0.3 | err_a@0.5 | err_chi@0.3 | err_bw@0.3 |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in sc["runs"]:
            if "err_s" not in r:
                lines.append(f"| {r['solver']} n={r.get('n_cells')} | | {r.get('rtol')} | failed "
                             f"| | | | | | | | | | |")
                continue
            errs = " | ".join(e(r[k]) for k in ("err_s", "err_a@0.2", "err_a@0.3", "err_a@0.5",
                                                 "err_chi@0.3", "err_bw@0.3"))
            if r["solver"] == "fem_gouge":
                tag = "**default** " if r.get("default") else ""
                lines.append(f"| {tag}FEM {r['integrator']} | {r['h_min']:g}/{r['h_max']:g} "
                             f"({r['cells']}) | {r['rtol']:g} | {r['solve_s']:.2f} | "
                             f"{r['setup_s']:.2f} | {r['steps']} | {r['rejected']} | "
                             f"{r['newton_its']} | {errs} |")
            else:
                lines.append(f"| FV SciPy BDF | n={r['n_cells']} | {r['rtol']:g} | "
                             f"{r['solve_s']:.2f} | {r['total_s'] - r['solve_s']:.2f} | "
                             f"nfev {r['nfev']} | | nlu {r['nlu']} | {errs} |")
        eq = sc["equal_accuracy"]
        h2h = eq.get("head_to_head") or {}
        setting = lambda b: ("-" if b is None else f"{b['h_min']:g}/{b['h_max']:g} "
                             f"({b['cells']} cells), rtol {b['rtol']:g}" if "cells" in b
                             else f"n = {b['n_cells']}, rtol {b['rtol']:g}")
        cost = lambda b: "-" if b is None else (f"{b['total_s']:.3f} s, err_s {e(b['err_s'])}, "
                                                f"err_a@0.3 {e(b['err_a@0.3'])}")
        margin = eq["fem_cheapest_within_margin"]
        lines += ["", f"Equal accuracy (err_s <= {ACCURACY['err_s']:g}, err_a@0.3 <= "
                      f"{ACCURACY['err_a@0.3']:g}; total = setup + solve, medians):", "",
                  "| | setting | total time, errors |", "|---|---|---|",
                  f"| cheapest FEM | {setting(eq['fem_cheapest'])} | {cost(eq['fem_cheapest'])} |",
                  f"| cheapest FEM within {eq['margin']:g} x the target | {setting(margin)} | "
                  f"{cost(margin)} |",
                  f"| cheapest FV reference | {setting(eq['fv_cheapest'])} | "
                  f"{cost(eq['fv_cheapest'])} |", "",
                  f"Default / cheapest FV: solve {eq.get('default_solve_over_fv_solve', 0):.2f}, "
                  f"total {eq.get('default_total_over_fv_total', 0):.2f}; head to head "
                  f"({h2h.get('rounds')} alternating rounds, whole calls, medians): FEM "
                  f"{h2h.get('fem_wall_s', 0):.3f} s, FV {h2h.get('fv_wall_s', 0):.3f} s, ratio "
                  f"{h2h.get('fem_over_fv_wall', 0):.2f} (CPU {h2h.get('fem_over_fv_cpu', 0):.2f}); "
                  f"target (default meets the accuracy, both ratios <= 1/3) met: "
                  f"**{eq.get('target_met (<= 1/3)')}**.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = options(argparse.ArgumentParser(description=__doc__.split("\n")[0]),
                 smoke="one mesh, rtol and FV setting, a coarse truth, 1 repeat (~15 s)")
    ap.add_argument("--scenarios", nargs="+")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="small ladder, 1 repeat")
    ap.add_argument("--tables", action="store_true",
                    help="print the markdown tables of the stored results and exit")
    args = parse(ap, argv)
    if args.tables:
        print(markdown_tables(read_results(args.results)[KEY]))
        return 0
    if args.quick or args.smoke:
        globals().update(SMOKE if args.smoke else QUICK)
        args.repeats = 1
    log = lambda msg: print(msg, flush=True)  # noqa: E731
    t0 = time.perf_counter()
    result = study(args.scenarios or list(SCENARIOS), args.repeats, log)
    result.update(machine=machine(ranks=1), versions=output.versions(), quick=args.quick,
                  smoke=args.smoke, date=now(), study_wall_s=time.perf_counter() - t0,
                  command=" ".join(sys.argv))
    write_results(result, args.results, key=KEY)
    plot(result, args.results.with_name("work_precision.png"))
    log(f"wrote {args.results} and {args.results.with_name('work_precision.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(run(main))
