"""Calibration: fit chosen parameters of a scenario to a measured stress-strain curve.

    data (load_data) -> model_curves (the forward model at the data's strains)
      -> Residuals (weights, uncertainties) -> fit (scipy.optimize.least_squares, bounds)
      -> standard errors, correlations, identifiability (singular values of the scaled
         Jacobian) -> optional posterior samples (sample_posterior, emcee) -> write (files)

The data file is CSV with a header row (lines starting with '#' are comments): `strain` and
`stress` (Pa) in every row; optional observables `grain_size` (m; the homogeneous model's a) and
`volume_strain` (dV/V0, negative for compaction; the model's compaction_work / p, Sec. VIII),
whose cells may be empty where nothing was measured; and per-point uncertainties
`<observable>_sigma` (same unit).  Observable k enters the residual vector as
weight_k (model - data) / sigma_k.  An observable without uncertainties (no column, no
sigmas={k: value}) is scaled by the RMS of its data instead; the covariance is then scaled by
the reduced chi-square (the residual scatter taken as the noise, as SciPy's curve_fit with
absolute_sigma=False).  docs/calibration.md has a worked example.
"""
from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .params import ParameterError, describe

# observable (data column) -> (unit, what the model reports for it)
OBSERVABLES = {
    "stress": ("Pa", "the shear stress s"),
    "grain_size": ("m", "the grain size a (homogeneous scenarios only)"),
    "volume_strain": ("1", "dV/V0 = compaction_work / p (negative: compaction)"),
}
SIGMA = "_sigma"
FREE_GROUPS = ("params", "initial")      # the groups whose float options can be fitted
MAX_DATA_BYTES = 64 << 20
DIFF_STEP = 1e-3         # finite-difference step of the Jacobian, relative to each parameter:
                         # well above the model's adaptive-step noise (rtol 1e-6)
STRUCTURAL = 1e-8        # singular value / largest below this: the combination does not enter
FLOW_FRACTION = 0.5      # "flowing": the plastic rate at least this fraction of gdot


class FitError(ParameterError):
    """The data cannot be fitted (no data where the model flows, parameters not identifiable,
    a model run that fails); the message says why."""


def _interrupted(runs: int):
    """The RunInterrupted of a fit stopped by SIGINT/SIGTERM (fem_gouge.signals) between two
    model runs: nothing is kept (the CLI's exit code is the signal's)."""
    from .runner import RunInterrupted
    from .signals import STOP
    exc = RunInterrupted(None, 0.0, STOP.signum)
    exc.args = (f"fit stopped by a signal after {runs} model runs; nothing was written",)
    return exc


# --- data ---------------------------------------------------------------------------------------
@dataclass
class Data:
    """A measured curve: strain (n,), values {observable: (n,) with NaN where not measured},
    sigma {observable: (n,)} for the observables with uncertainties, the file's comments."""
    strain: np.ndarray
    values: dict
    sigma: dict
    comments: list = field(default_factory=list)
    source: str = "<data>"

    def count(self) -> int:
        return int(sum(np.isfinite(v).sum() for v in self.values.values()))


def load_data(path) -> Data:
    """Read and check a data file (see the module docstring); ParameterError naming the file,
    the line and the column of what is wrong."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_DATA_BYTES:
            raise ParameterError(f"data file {path}: larger than {MAX_DATA_BYTES >> 20} MiB")
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"data file {path}: cannot be read ({exc})") from None
    lines = text.splitlines()
    comments = [ln.lstrip()[1:].strip() for ln in lines if ln.lstrip().startswith("#")]
    rows = [(i + 1, next(csv.reader([ln]))) for i, ln in enumerate(lines)
            if ln.strip() and not ln.lstrip().startswith("#")]       # (line number, cells)
    if not rows:
        raise ParameterError(f"data file {path}: no header row (expected columns strain, stress)")
    header = [h.strip() for h in rows[0][1]]
    known = ["strain"] + [n + s for n in OBSERVABLES for s in ("", SIGMA)]
    unknown = [h for h in header if h not in known]
    if unknown:
        raise ParameterError(f"data file {path}: unknown column(s) {', '.join(map(repr, unknown))}; "
                             f"the columns are {', '.join(known)}")
    if len(set(header)) < len(header):
        raise ParameterError(f"data file {path}: a column is repeated in the header")
    missing = [c for c in ("strain", "stress") if c not in header]
    if missing:
        raise ParameterError(f"data file {path}: missing column(s) {', '.join(missing)}")
    for h in header:
        if h.endswith(SIGMA) and h[:-len(SIGMA)] not in header:
            raise ParameterError(f"data file {path}: column {h} without {h[:-len(SIGMA)]}")
    body = rows[1:]
    if not body:
        raise ParameterError(f"data file {path}: no data rows")
    line_of = np.array([n for n, _ in body])
    table = {h: np.full(len(body), np.nan) for h in header}
    for i, (line, row) in enumerate(body):
        if len(row) != len(header):
            raise ParameterError(f"data file {path}: line {line} has {len(row)} values, the "
                                 f"header {len(header)}")
        for h, cell in zip(header, row):
            cell = cell.strip()
            required = h in ("strain", "stress")
            if not cell and not required:
                continue          # not measured at this strain
            try:
                x = float(cell)
            except ValueError:
                x = math.nan
            if not math.isfinite(x):
                raise ParameterError(f"data file {path}: line {line}, column {h}: {cell!r} is not "
                                     "a finite number" + ("" if required else
                                                         " (leave the cell empty if not measured)"))
            table[h][i] = x
    strain = table["strain"]
    bad = np.flatnonzero(np.diff(strain) <= 0)
    if bad.size:
        i = int(bad[0])
        after, before = float(strain[i + 1]), float(strain[i])    # repr 0.1, not np.float64(0.1)
        raise ParameterError(f"data file {path}: strain must increase strictly; line "
                             f"{line_of[i + 1]} ({after!r}) follows {before!r}")
    if strain[0] < 0:
        raise ParameterError(f"data file {path}: negative strain {float(strain[0])!r} (the model starts "
                             "at strain 0)")
    values = {n: table[n] for n in OBSERVABLES if n in table}
    sigma = {}
    for n in values:
        if n + SIGMA in table:
            s = table[n + SIGMA]
            measured = np.isfinite(values[n])
            if np.any(np.isnan(s[measured])) or np.any(s[measured] <= 0):
                i = int(np.flatnonzero(measured & ~(s > 0))[0])
                raise ParameterError(f"data file {path}: line {line_of[i]}, column {n}{SIGMA}: every "
                                     f"measured {n} needs an uncertainty > 0")
            sigma[n] = s
    return Data(strain, values, sigma, comments, str(path))


def write_data(path, data: Data):
    """Write data in the format load_data reads, its comments as '#' lines first."""
    columns = [(n, data.values[n], data.values[n]) for n in data.values]
    columns += [(n + SIGMA, data.sigma[n], data.values[n]) for n in data.values if n in data.sigma]
    with open(path, "w", newline="") as fh:
        for c in data.comments:
            fh.write(f"# {c}\n")
        w = csv.writer(fh)
        w.writerow(["strain"] + [c[0] for c in columns])
        for i, g in enumerate(data.strain):
            w.writerow([repr(float(g))] + [repr(float(v[i])) if np.isfinite(measured[i]) else ""
                                           for _, v, measured in columns])


def synthetic_data(scn, strains, noise: dict, seed: int, every: dict | None = None,
                   comments=()) -> Data:
    """Data made by the model: scn's observables at strains plus Gaussian noise, noise
    {observable: sigma} with sigma a number (absolute) or a text 'X%' (relative to the
    value); every {observable: k}: measured at every k-th strain only (and the last)."""
    strains = np.asarray(strains, dtype=float)
    rng = np.random.default_rng(seed)
    exact = model_curves(scn, strains, tuple(noise))
    values, sigma = {}, {}
    for n, spec in noise.items():
        sd = (float(spec[:-1]) / 100 * np.abs(exact[n]) if isinstance(spec, str)
              else np.full(strains.size, float(spec)))
        y = exact[n] + sd * rng.standard_normal(strains.size)
        k = (every or {}).get(n, 1)
        skip = np.ones(strains.size, bool)
        skip[::k] = False
        skip[-1] = False
        y[skip] = np.nan
        values[n], sigma[n] = y, sd
    return Data(strains, values, sigma, list(comments), "<synthetic>")


def check_data(data: Data, scn):
    """Refuse data the scenario cannot be compared with."""
    end = scn.loading.end_strain
    if data.strain[-1] > end * (1 + 1e-12):
        raise ParameterError(f"{data.source}: the data reach strain {data.strain[-1]:g}, beyond "
                             f"the scenario's end_strain = {end:g} (set end_strain)")
    if "grain_size" in data.values and scn.dim > 0:
        raise ParameterError(f"{data.source}: grain_size data need a homogeneous scenario ("
                             f"{scn.name} is a {scn.kind}: it reports the grain size at the "
                             "centre and the edge, not the layer's)")


# --- the forward model --------------------------------------------------------------------------
def model_curves(scn, strains: np.ndarray, observables) -> dict:
    """The scenario's observables at the given (increasing) strains: one run to the last
    strain, its series interpolated (monotone cubic, PCHIP) between the accepted steps.  The one
    place a fit runs the model: through fem_gouge.batch, whose band forms take the parameters as
    Constants, so that a new parameter value does not compile the forms again."""
    from scipy.interpolate import PchipInterpolator

    from .batch import Batch
    result = Batch(scn.with_options(end_strain=float(strains[-1]))).run()
    if result.series is None:
        raise FitError(f"the model fails: {result.error}")
    series = result.series
    g = series["strain"]
    columns = {"stress": series["stress"], "volume_strain": series["compaction_work"] / scn.params.p}
    if "a" in series:
        columns["grain_size"] = series["a"]
    gdot_pl = series["gdot_pl"] if "gdot_pl" in series else series["mean_gdot_pl"]
    columns["flowing"] = gdot_pl / scn.loading.gdot
    return {k: PchipInterpolator(g, columns[k])(strains) for k in observables}


def _values_text(scn, names) -> str:
    opts = scn.options()
    return ", ".join(f"{n} = {opts[n]:.6g}" for n in names)


# --- free parameters ------------------------------------------------------------------------
@dataclass
class Free:
    """One fitted parameter: its start value and bounds (closed: least_squares keeps its
    iterates strictly inside, so an open bound is never reached)."""
    name: str
    start: float
    lo: float
    hi: float
    unit: str = ""
    doc: str = ""

    @property
    def scale(self) -> float:
        """The unit the optimiser measures it in: its start value (or the bound width)."""
        if self.start != 0:
            return abs(self.start)
        width = self.hi - self.lo
        return width if math.isfinite(width) and width > 0 else 1.0


def free_parameters(scn, names, bounds: dict | None = None) -> list[Free]:
    """The Free parameters `names` of scn (float options of FREE_GROUPS), bounded by their
    allowed ranges narrowed by bounds {name: (lo, hi)}."""
    from .scenario import GROUPS
    bounds = dict(bounds or {})
    if not names:
        raise ParameterError("--free: name at least one parameter to fit")
    if len(set(names)) < len(names):
        raise ParameterError(f"--free {','.join(names)}: a parameter is named twice")
    allowed = {}
    for g in FREE_GROUPS:
        obj = getattr(scn, g)
        docs = {d["name"]: d for d in describe(obj, range_in_doc=False)}
        for f in fields(GROUPS[g]):
            if f.type in ("float", float) and "lo" in f.metadata:
                allowed[f.name] = (f, getattr(obj, f.name), docs[f.name])
    out = []
    for n in names:
        if n not in allowed:
            raise ParameterError(f"--free {n}: not a fittable parameter; choose among "
                                 f"{', '.join(sorted(allowed))}")
        f, value, d = allowed[n]
        lo, hi = float(f.metadata["lo"]), float(f.metadata["hi"])
        if n in bounds:
            blo, bhi = bounds.pop(n)
            if not (lo <= blo < bhi <= hi):
                raise ParameterError(f"--bounds {n}={blo:g}:{bhi:g}: expected lo < hi within "
                                     f"{n}'s range {f.metadata['range']}")
            lo, hi = blo, bhi
        if not math.isfinite(value) or not lo <= value <= hi \
                or (value == lo and f.metadata["lo_open"]) or (value == hi and f.metadata["hi_open"]):
            raise ParameterError(f"--free {n}: start value {value!r} is not inside its bounds "
                                 f"[{lo:g}, {hi:g}] (set it with --set {n}=VALUE)")
        if value in (lo, hi):
            raise ParameterError(f"--free {n}: start value {value!r} is on a bound; start inside "
                                 f"(--set {n}=VALUE or --bounds)")
        out.append(Free(n, float(value), lo, hi, d["unit"], d["doc"]))
    if bounds:
        raise ParameterError(f"--bounds {', '.join(bounds)}: not among the --free parameters")
    return out


# --- residuals ----------------------------------------------------------------------------------
class Residuals:
    """r(values) = weight_k (model_k - data_k) / sigma_k over every measured point of every
    observable k (in the order of data.values), and the model runs it took."""

    def __init__(self, scn, data: Data, free: list[Free], weights: dict | None = None,
                 sigmas: dict | None = None):
        self.scn, self.data, self.free = scn, data, free
        weights, sigmas = dict(weights or {}), dict(sigmas or {})
        for what, given in (("--weight", weights), ("--sigma", sigmas)):
            for n, v in given.items():
                if n not in data.values:
                    raise ParameterError(f"{what} {n}: no column {n} in {data.source}")
                if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                    raise ParameterError(f"{what} {n}={v!r}: expected a number > 0")
        for n in sigmas:
            if n in data.sigma:
                raise ParameterError(f"--sigma {n}: {data.source} has a column {n}{SIGMA}")
        self.observables = list(data.values)
        self.masks = {n: np.isfinite(data.values[n]) for n in self.observables}
        self.absolute = True
        self.scales = {}          # observable -> per-point factor weight / sigma
        for n in self.observables:
            measured = data.values[n][self.masks[n]]
            if n in data.sigma:
                sigma = data.sigma[n][self.masks[n]]
            elif n in sigmas:
                sigma = np.full(measured.size, float(sigmas[n]))
            else:
                self.absolute = False
                rms = float(np.sqrt(np.mean(measured ** 2)))
                sigma = np.full(measured.size, rms if rms > 0 else 1.0)
            self.scales[n] = weights.get(n, 1.0) / sigma
        self.evaluations = 0

    def scenario(self, values) -> object:
        return self.scn.with_options(**{f.name: float(v) for f, v in zip(self.free, values)})

    def curves(self, values, extra=()) -> dict:
        from .signals import STOP
        if STOP.signum is not None:
            raise _interrupted(self.evaluations)
        self.evaluations += 1
        try:
            return model_curves(self.scenario(values), self.data.strain,
                                tuple(self.observables) + tuple(extra))
        except FitError as exc:
            raise FitError(f"at {_values_text(self.scenario(values), self.names)}: {exc}") from None

    @property
    def names(self) -> list:
        return [f.name for f in self.free]

    def of_curves(self, curves: dict) -> np.ndarray:
        return np.concatenate([self.scales[n] * (curves[n] - self.data.values[n])[self.masks[n]]
                               for n in self.observables])

    def __call__(self, values) -> np.ndarray:
        return self.of_curves(self.curves(values))


# --- the fit ------------------------------------------------------------------------------------
@dataclass
class FitResult:
    free: list
    values: np.ndarray
    stderr: np.ndarray
    correlation: np.ndarray
    chi2: float
    dof: int
    absolute: bool
    singular_values: np.ndarray       # of the scaled Jacobian, largest first
    combinations: np.ndarray          # rows: the parameter combinations (right singular vectors)
    not_identifiable: list            # messages, empty if every combination is determined
    at_bound: list
    curves: dict                      # observable -> model at the data's strains (best fit)
    evaluations: int
    wall_s: float
    message: str
    posterior: np.ndarray | None = None     # samples (n, m), from sample_posterior
    acceptance: float | None = None

    @property
    def names(self) -> list:
        return [f.name for f in self.free]

    def table(self) -> str:
        """The fitted values, standard errors and bounds as text."""
        w = max(8, *(len(n) for n in self.names))
        lines = [f"{'parameter':{w}s} {'start':>12s} {'fitted':>12s} {'std err':>11s} "
                 f"{'rel':>7s}  bounds"]
        for f, v, e in zip(self.free, self.values, self.stderr):
            rel = f"{100 * e / abs(v):6.2f}%" if v != 0 else "     - "
            flag = "  at a bound" if f.name in self.at_bound else ""
            lines.append(f"{f.name:{w}s} {f.start:12.6g} {v:12.6g} {e:11.4g} {rel}  "
                         f"[{f.lo:g}, {f.hi:g}] {f.unit if f.unit not in ('1', '-') else ''}"
                         f"{flag}".rstrip())
        kind = "absolute (the data's uncertainties)" if self.absolute else \
            "scaled by the reduced chi-square (no uncertainties given)"
        lines.append(f"chi2 = {self.chi2:.6g}, {self.dof} degrees of freedom, reduced "
                     f"{self.chi2 / max(self.dof, 1):.4g}; standard errors {kind}")
        lines.append("correlation:")
        for n, row in zip(self.names, self.correlation):
            lines.append(f"  {n:{w}s} " + " ".join(f"{c:7.3f}" for c in row))
        lines.append("singular values of the scaled Jacobian: "
                     + ", ".join(f"{s:.4g}" for s in self.singular_values))
        lines.extend(self.not_identifiable)
        return "\n".join(lines)

    def summary(self) -> dict:
        finite = lambda x: x if math.isfinite(x) else None       # noqa: E731 (JSON: no inf)
        out = dict(parameters={f.name: dict(start=f.start, value=float(v), stderr=finite(e),
                                            lo=finite(f.lo), hi=finite(f.hi), unit=f.unit, doc=f.doc,
                                            at_bound=f.name in self.at_bound)
                               for f, v, e in zip(self.free, self.values, self.stderr)},
                   correlation=self.correlation, chi2=self.chi2, dof=self.dof,
                   absolute_sigma=self.absolute, singular_values=self.singular_values,
                   combinations=self.combinations, identifiable=not self.not_identifiable,
                   not_identifiable=self.not_identifiable, model_runs=self.evaluations,
                   wall_time_s=self.wall_s, optimizer=self.message)
        if self.posterior is not None:
            out["posterior"] = dict(samples=len(self.posterior),
                                    acceptance_fraction=self.acceptance,
                                    mean=self.posterior.mean(axis=0),
                                    std=self.posterior.std(axis=0, ddof=1))
        return out


def scaled_jacobian(jac: np.ndarray, values: np.ndarray, free: list[Free], s2: float):
    """d r / d ln(value) per parameter (d r / d value times |value|, or times the parameter's
    scale where it is 0), divided by sqrt(s2): its singular values are the inverse relative
    standard errors of the parameter combinations (the right singular vectors)."""
    mag = np.array([abs(v) if v != 0 else f.scale for v, f in zip(values, free)])
    return jac * mag / math.sqrt(s2)


def identifiability(js: np.ndarray, names, max_rel_error: float) -> tuple:
    """(singular values, combinations, messages) of the scaled Jacobian js; a message for each
    combination the data determine to worse than max_rel_error (relative), or not at all."""
    _, sv, vt = np.linalg.svd(js, full_matrices=False)
    messages = []
    top = sv[0] if sv.size and sv[0] > 0 else 1.0
    for s, v in zip(sv, vt):
        if s <= STRUCTURAL * top or 1.0 / max(s, 1e-300) > max_rel_error:
            terms = " ".join(f"{c:+.3f} ln({n})" for c, n in sorted(zip(v, names),
                                                                     key=lambda t: -abs(t[0]))
                             if abs(c) >= 0.05)
            how = "not at all" if s <= STRUCTURAL * top else f"only to +-{100 / s:.3g} %"
            messages.append(f"not identifiable: singular value {s:.3g} (largest {top:.3g}): the "
                            f"data determine {terms} {how}")
    return sv, vt, messages


def _jacobian(res: Residuals, values: np.ndarray, r0: np.ndarray) -> np.ndarray:
    """Forward differences of r in each parameter, steps DIFF_STEP x scale, turned back from a
    bound."""
    jac = np.empty((r0.size, values.size))
    for j, f in enumerate(res.free):
        h = DIFF_STEP * f.scale
        x = values.copy()
        x[j] = values[j] + h if values[j] + h < f.hi else values[j] - h
        jac[:, j] = (res(x) - r0) / (x[j] - values[j])
    return jac


def fit(scn, data: Data, names, bounds=None, weights=None, sigmas=None,
        max_rel_error: float = 1.0, max_runs: int = 2000, log=None) -> FitResult:
    """Least-squares fit of the parameters `names` of scn to data (scipy.optimize.least_squares,
    trust-region reflective within the bounds).  FitError, before the fit, if no data lie where
    the model at the start values flows, or a parameter combination does not enter the
    residuals at all; after it, result.not_identifiable lists the combinations the data
    determine to worse than max_rel_error."""
    from scipy.optimize import least_squares
    check_data(data, scn)
    free = free_parameters(scn, names, bounds)
    res = Residuals(scn, data, free, weights, sigmas)
    n_data, m = data.count(), len(free)
    if n_data <= m:
        raise FitError(f"{data.source}: {n_data} data points for {m} free parameters")
    t0 = time.perf_counter()
    if log is not None:
        log(f"fit: {m} parameters to {n_data} data points of {', '.join(res.observables)}")
    start = np.array([f.start for f in free])
    curves = res.curves(start, extra=("flowing",))
    flowing = curves["flowing"] >= FLOW_FRACTION
    if flowing.sum() < m:
        where = (f"it flows (gdot_pl >= {FLOW_FRACTION:g} gdot) at {int(flowing.sum())} of "
                 f"the {len(flowing)} data strains" if flowing.any() else
                 f"it does not flow (gdot_pl >= {FLOW_FRACTION:g} gdot) up to the data's last "
                 f"strain {data.strain[-1]:g}")
        raise FitError(f"no data in the flow regime: at the start values, {where}; the "
                       f"parameters of the flow cannot be fitted to elastic loading")
    r0 = res.of_curves(curves)
    s2 = 1.0 if res.absolute else float(r0 @ r0) / (r0.size - m)
    _, _, messages = identifiability(scaled_jacobian(_jacobian(res, start, r0), start, free, s2),
                                     [f.name for f in free], math.inf)
    if messages:
        raise FitError(f"at the start values ({_values_text(res.scenario(start), names)}), "
                       + "; ".join(messages) + "; fix or drop a parameter of the combination")
    scale = np.array([f.scale for f in free])

    def residual(x):
        if log is not None and res.evaluations % 10 == 0:
            log(f"fit: model run {res.evaluations}")
        return res(x * scale)

    out = least_squares(residual, start / scale, bounds=(np.array([f.lo for f in free]) / scale,
                                                         np.array([f.hi for f in free]) / scale),
                        method="trf", diff_step=DIFF_STEP, x_scale=1.0, max_nfev=max_runs)
    values = out.x * scale
    r = out.fun
    chi2 = float(r @ r)
    dof = r.size - m
    s2 = 1.0 if res.absolute else chi2 / dof
    jac = out.jac / scale                         # d r / d value
    _, sv_raw, vt_raw = np.linalg.svd(jac, full_matrices=False)
    inv = np.where(sv_raw > STRUCTURAL * sv_raw[0], 1.0 / np.maximum(sv_raw, 1e-300) ** 2, np.inf)
    cov = (vt_raw.T * inv) @ vt_raw * s2
    with np.errstate(invalid="ignore"):
        stderr = np.sqrt(np.diag(cov))
        corr = cov / np.outer(stderr, stderr)
    sv, combos, messages = identifiability(scaled_jacobian(jac, values, free, s2),
                                           [f.name for f in free], max_rel_error)
    tol = 1e-6
    at_bound = [f.name for f, v in zip(free, values)
                if v - f.lo <= tol * f.scale or f.hi - v <= tol * f.scale]
    best = res.curves(values)
    return FitResult(free, values, stderr, corr, chi2, dof, res.absolute, sv, combos, messages,
                     at_bound, best, res.evaluations, time.perf_counter() - t0,
                     f"{out.message} ({out.nfev} evaluations)")


# --- posterior ----------------------------------------------------------------------------------
def sample_posterior(scn, data: Data, result: FitResult, weights=None, sigmas=None,
                     walkers: int = 0, steps: int = 200, burn: int = 50, seed: int = 0,
                     log=None) -> FitResult:
    """Sample the posterior exp(-chi2 / (2 s2)) with flat priors within the bounds by emcee's
    affine-invariant ensemble (s2 = 1 with the data's uncertainties, else the best fit's
    reduced chi-square), walkers (default 2 m + 2, at least 8) started in a small ball around
    the best fit; the first `burn` steps of each walker are dropped.  A model run that fails
    counts as zero probability.  Returns result with posterior and acceptance set, its model
    runs and wall time added to the fit's."""
    import emcee
    free = result.free
    m = len(free)
    walkers = walkers or max(8, 2 * m + 2)
    if walkers < 2 * m or walkers % 2:
        raise ParameterError(f"--walkers {walkers}: emcee needs an even number of walkers, at "
                             f"least twice the {m} free parameters")
    if not 0 <= burn < steps:
        raise ParameterError(f"--burn {burn}: expected 0 <= burn < steps ({steps})")
    t0 = time.perf_counter()
    res = Residuals(scn, data, free, weights, sigmas)
    s2 = 1.0 if result.absolute else result.chi2 / result.dof
    lo, hi = np.array([f.lo for f in free]), np.array([f.hi for f in free])

    def log_prob(x):
        if np.any(x <= lo) or np.any(x >= hi):
            return -np.inf
        try:
            r = res(x)
        except FitError:
            return -np.inf
        if log is not None and res.evaluations % 100 == 0:
            log(f"posterior: model run {res.evaluations} of {walkers * steps}")
        return -0.5 * float(r @ r) / s2

    rng = np.random.default_rng(seed)
    scale = np.array([f.scale for f in free])
    spread = np.where(np.isfinite(result.stderr), result.stderr, 0.0)
    spread = np.clip(spread, 1e-6 * scale, 0.1 * scale)
    p0 = result.values + 0.1 * spread * rng.standard_normal((walkers, m))
    p0 = np.clip(p0, lo + 1e-9 * scale, hi - 1e-9 * scale)
    sampler = emcee.EnsembleSampler(walkers, m, log_prob)
    sampler.random_state = np.random.RandomState(seed).get_state()    # reproducible moves
    sampler.run_mcmc(p0, steps)
    result.posterior = sampler.get_chain(discard=burn, flat=True)
    result.acceptance = float(np.mean(sampler.acceptance_fraction))
    result.evaluations += res.evaluations
    result.wall_s += time.perf_counter() - t0
    return result


# --- files --------------------------------------------------------------------------------------
def claim(out, force: bool, data: Data):
    """Claim the output directory of a fit before it starts (fem_gouge.output.claim_new: never
    a directory that is not fem_gouge's, an existing one only with force)."""
    from . import output
    return output.claim_new(Path(out), force, {"fit": data.source})


def write(claim, scn, data: Data, result: FitResult) -> Path:
    """Into the claimed directory (claim): fit.json (the report: fitted values, standard
    errors, correlations, singular values, the scenario's options, the data's source and
    comments), fit.csv (data, model, residual per observable), fit.png, and with posterior
    samples posterior.csv and corner.png (Claim.publishing publishes it)."""
    from . import output, plots
    stage = claim.stage
    report = dict(scenario=scn.name, data=data.source, data_comments=data.comments,
                  data_points={n: int(np.isfinite(v).sum()) for n, v in data.values.items()},
                  **result.summary(),
                  options=scn.with_options(**dict(zip(result.names, map(float, result.values))))
                  .options(), versions=output.versions())
    output.write_json(stage / "fit.json", report)
    with open(stage / "fit.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["strain"] + [f"{n}{s}" for n in data.values
                                 for s in ("", "_model", "_residual")])
        for i, g in enumerate(data.strain):
            row = [repr(float(g))]
            for n, v in data.values.items():
                model = float(result.curves[n][i])
                row += ["", repr(model), ""] if not np.isfinite(v[i]) else \
                    [repr(float(v[i])), repr(model), repr(float(v[i]) - model)]
            w.writerow(row)
    plots.fit_curves(data.strain, data.values, data.sigma, result.curves, stage / "fit.png")
    if result.posterior is not None:
        np.savetxt(stage / "posterior.csv", result.posterior, delimiter=",",
                   header=",".join(result.names), comments="")
        plots.corner_plot(result.posterior, result.names, result.values, stage / "corner.png")
    return claim.out
