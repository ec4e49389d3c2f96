"""Stability checks of a band run for the hard-case suite (tests/test_hard_cases.py,
benchmarks/hard_cases.py).

    outcome = checked_run(scn)            # steps scn to its end strain, checking every step
    outcome.status                        # 'complete' or 'stopped' (runner.SolverError)
    outcome.violations                    # [] when every invariant held

A run must either complete with, at every accepted step and every node,
    chi > 0,   0 < a <= a0,   a(t_{n+1}) <= a(t_n)  (eq:adot3: da/dt <= 0; to round-off),
    Lambda > 0 (closure='transient'), finite fields and series, and the first-law residual
    (eq:first_law) the one the model implies, -p eps_Z Delta<Lambda> - diffusion work
    (fem_gouge.energy.predicted_residual), to the time-integration error (first_law_gap)
(the node checks but a <= a0 are fem_gouge.problem.violations, the admissibility rule of the
problems' trial states),
or stop with runner.SolverError whose message says what failed and at which strain.  Any other
exception propagates (a crash is a failure of the suite, not an outcome).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import runner
from ..energy import DIFFUSION, RESIDUAL, predicted_residual
from ..problem import A_ROUNDOFF, violations

# allowed |first-law residual - predicted|: RTOL of the predicted residual plus ATOL of the work
# scale, the plastic work or, before the flow has done much, s0 times the strain (what flow at the
# yield stress would have done; at least 1 J/m^3): at the onset of a burst after long elastic
# steps the plastic work is a few J/m^3 and its trapezoid error, ~1 % of it in the transient
# closure at chibar = 0.09, is no sign of a wrong rate.  The time-integration error of the hard cases is up to 6 % of the
# prediction (32 % with backward Euler, first order); a dropped Lambda-dot term is 100 %, a wrong
# fracture or compaction rate many times more (docs/model.md, "Energy budget")
FIRST_LAW_RTOL = 0.5
FIRST_LAW_ATOL = 1e-5


@dataclass
class Outcome:
    scenario: str
    status: str                       # 'complete' | 'stopped'
    message: str = ""
    end_strain: float = 0.0           # strain reached
    steps: int = 0
    rejected: int = 0
    newton_its: int = 0
    wall_s: float = 0.0
    peak_stress: float = math.nan
    final: dict = field(default_factory=dict)
    violations: list = field(default_factory=list)


def check_step(prof: dict, prev_a, a0: float, where: str) -> list:
    """Invariant violations of one accepted state (profile arrays sorted by y), in words: the
    admissibility rule every problem applies (problem.violations: finite, chi > 0, a > 0, a not
    grown past prev_a by more than round-off, Lambda > 0 where it is an unknown: a profile with
    an m column), each judged at the nodes where its field is finite
    and told with where, the extreme value and the y of the worst increase; and a <= a0 (to
    round-off)."""
    transient = "m" in prof                # the transient closure's Lambda and m are unknowns
    names = ("chi", "a", "gdot_pl") + (("Lambda", "m") if transient else ())
    fields = {name: np.asarray(prof[name]) for name in names}
    chi, a = fields["chi"], fields["a"]
    at = np.isfinite(a)
    chi_f, a_f = chi[np.isfinite(chi)], a[at]
    Lam_f = fields["Lambda"][np.isfinite(fields["Lambda"])] if transient else None
    # a node whose previous a is not finite (reported then) has no increase to judge
    old_f = None if prev_a is None else np.where(np.isfinite(prev_a), prev_a, np.inf)[at]
    non_finite, chi_low, a_low, grew, Lam_low = violations(   # the order of problem.VIOLATIONS
        chi_f, a_f, old_f, finite=all(np.all(np.isfinite(v)) for v in fields.values()),
        Lam=Lam_f)
    out = []
    if non_finite:
        out += [f"non-finite {name} {where}" for name, v in fields.items()
                if not np.all(np.isfinite(v))]
    if chi_low:
        out.append(f"chi <= 0 {where} (min {chi_f.min():.3g})")
    if a_low or np.any(a_f > a0 * (1 + A_ROUNDOFF)):
        out.append(f"a outside (0, a0] {where} (range {a_f.min():.3g} .. {a_f.max():.3g})")
    if Lam_low:
        out.append(f"Lambda <= 0 {where} (min {Lam_f.min():.3g})")
    if grew:
        i = int(np.argmax(a_f / old_f))
        out.append(f"a increased {where} at y = {np.asarray(prof['y'])[at][i]:.4g} "
                   f"(by {a_f[i] / old_f[i] - 1:.2e} relative)")
    return out


def mean_Lambda(prof: dict) -> float:
    """The domain mean of Lambda over a 1-D band profile (sorted by y) by the trapezoidal rule,
    which on P1 intervals is the vertex rule of the band's own means."""
    y = np.asarray(prof["y"])
    return float(np.trapz(prof["Lambda"], y) / (y[-1] - y[0]))


def check_first_law(P, row: dict, Lambda_now: float, Lambda_start: float, where: str) -> list:
    """The first-law residual of a band's series row against the one the model implies
    (energy.predicted_residual, from the mean Lambda now and at the start), in words."""
    predicted = predicted_residual(P, Lambda_now, Lambda_start, row[DIFFUSION])
    work = max(abs(row["plastic_work"]), P.s0 * row["strain"], 1.0)
    allowed = FIRST_LAW_RTOL * abs(predicted) + FIRST_LAW_ATOL * work
    if not abs(row[RESIDUAL] - predicted) <= allowed:
        return [f"first-law residual {row[RESIDUAL]:.6g} J/m^3 {where}, the model's "
                f"{predicted:.6g} (allowed difference {allowed:.3g})"]
    return []


def check_series(series: dict) -> list:
    return [f"non-finite series column {c}" for c, v in series.items()
            if not np.all(np.isfinite(v))]


def checked_run(scn, every: int = 1) -> Outcome:
    """Run scn (a 1-D band scenario) with runner.simulate, checking every `every`-th accepted
    step."""
    if scn.dim != 1:
        raise ValueError(f"checked_run: {scn.name} is not a 1-D band (kind {scn.kind!r})")
    problem = runner.build_problem(scn)
    g = scn.loading.gdot
    a0 = scn.params.a0
    state = {"prev_a": None, "violations": [], "Lambda_start": None}

    def checked(info):
        return info.step % every == 0

    def on_step(problem, row, info):
        if info is not None and not checked(info):
            return
        prof = problem.profile()
        where = f"at strain {row['strain']:.6g}"
        v = check_step(prof, state["prev_a"], a0, where)
        if state["Lambda_start"] is None:            # the initial row comes first
            state["Lambda_start"] = mean_Lambda(prof)
        v += check_first_law(scn.params, row, mean_Lambda(prof), state["Lambda_start"], where)
        state["violations"] += v
        state["prev_a"] = np.asarray(prof["a"]).copy()

    t0 = time.perf_counter()
    out = Outcome(scenario=scn.name, status="complete")
    try:
        series, stepper = runner.simulate(scn, problem=problem, on_step=on_step,
                                           needs_state=checked)
    except runner.SolverError as exc:
        out.status, out.message = "stopped", str(exc)
        out.end_strain = problem.t * g
        out.violations = state["violations"]
        out.wall_s = time.perf_counter() - t0
        return out
    st = stepper.state
    out.wall_s = time.perf_counter() - t0
    out.end_strain = float(series["strain"][-1])
    out.steps, out.rejected, out.newton_its = st.steps, st.rejected, st.newton_its
    out.peak_stress = float(np.max(series["stress"]))
    out.final = {c: float(series[c][-1]) for c in ("stress", "chi_center", "a_center",
                                                    "band_width", "a_edge")}
    out.violations = state["violations"] + check_series(series)
    return out


def hard_cases(end_strain: float, coarsest: float = 0.5) -> dict:
    """The stability suite of issue 4 as {name: options}: extreme rates, compactivities,
    sharpness, breakage and diffusion, a mesh of cells of size `coarsest`, and a first step as
    long as the whole run (backward Euler and BDF2)."""
    huge = dict(dt_initial_strain=end_strain, dt_max_strain=end_strain)
    return {
        "gdot=1e-3": dict(gdot=1e-3),
        "gdot=1e3": dict(gdot=1e3),
        "chibar=0.04": dict(chibar=0.04, chip=0.04 / 8),
        "chibar=0.09": dict(chibar=0.09, chip=0.09 / 8),
        "k=100": dict(k=100.0),
        "kappa0=1": dict(kappa0=1.0),
        "D0=0": dict(D0=0.0),
        "D0=1e5": dict(D0=1e5),
        f"cells of {coarsest:g} m": dict(h_min=coarsest, h_max=coarsest),
        "huge first step": huge,
        "huge first step, euler": dict(huge, integrator="euler"),
    }

