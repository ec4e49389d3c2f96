"""Scenarios: what to run.  A scenario is a TOML file (the built-in ones are in
fem_gouge/scenarios/) with a name, a kind and option tables:

    name = "homogeneous-fast"
    kind = "homogeneous"          # homogeneous (0-D) | band (1-D) | layer | elastic-layer (2-D)
    description = "..."
    [params]    physical constants and model options  (fem_gouge.params.Params)
    [loading]   imposed strain rate, initial stress, end strain
    [initial]   initial compactivity chi(y, 0) = chibar + chip sech(k y / L)  (eq:x_init);
                on a 2-D layer the sech term times 1 + amplitude p(x) (fem_gouge.layer)
    [mesh]      geometry and grading (band and layer kinds)
    [solver]    time stepping and Newton options
    [output]    output cadence and profile strains

Every option has a unique name, so `--set name=value` needs no table prefix.
"""
from __future__ import annotations

import dataclasses
import math
import os
import re
import stat
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path

import numpy as np

from .params import MAX_LIST, Params, ParameterError, field_kind, option, validate_fields
from .stepping import METHODS, StepperOptions

# kind -> spatial dimension of its problem
KINDS = {"homogeneous": 0, "band": 1, "layer": 2, "elastic-layer": 2}
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
MAX_FILE_BYTES = 1 << 20          # a scenario file is a few hundred bytes; refuse above 1 MiB
MAX_DESCRIPTION = 2000
STRAIN_MAX = "100"
STRAIN_WHY = "a strain of 100 is far past any steady state of the paper's runs (~1)"
STRAIN_STEP_WHY = "a step is a fraction of the unit strain scale; a larger one skips the dynamics"
LENGTH_MAX = "1e4"
LENGTH_WHY = "a gouge layer is at most ~1 km thick"
COUNT_MAX = "1e9"
MAX_CORRELATION = 10.0    # correlation_length / W: beyond ~17 the random field's modes underflow
MIN_LANDING = 1e-9        # relative to the time: a shorter landing step is round-off


@dataclass(frozen=True)
class Loading:
    gdot: float = option(0.1, "gdot", "1/s", "eq:sdot", "imposed total strain rate", bounds="(0, 1e6]",
                     why="quasi-static: above 1e6 /s the inertial number tau(a0) gdot of any gouge "
                         "(tau(a0) = 8e-7 s here) approaches 1")
    s_init: float = option(0.01, "s(0)", "Pa", "Sec. VIII", "initial shear stress", bounds="[0, 1e10]",
                       why="a stress above 10 GPa is no fault gouge")
    end_strain: float = option(1.0, "gamma_end", "1", "-", "total strain gdot t at which the run stops",
                           bounds=f"(0, {STRAIN_MAX}]", why=STRAIN_WHY)

    def __post_init__(self):
        validate_fields(self)


@dataclass(frozen=True)
class InitialChi:
    chibar: float = option(0.055, "chi_bar", "1", "eq:x_init", "background initial compactivity",
                       bounds="(0, 1)", why="chi is in units of eps_Z a^3; the STZ theory needs "
                                           "chi < 1 (and chibar + chip < chi_hat0)")
    chip: float = option(0.0, "chi_p", "1", "eq:x_init", "amplitude of the sech perturbation",
                     bounds="[0, 1)", why="chibar + chip must stay below chi_hat0 < 1")
    k: float = option(10.0, "k", "1", "eq:x_init", "perturbation sharpness: width L/k",
                  bounds="(0, 700]", why="sech(k y / L) = 1/cosh overflows at the edges |y| = L "
                                        "for k > 710")
    perturbation: str = option("none", "-", "-", "eq:x_init", "2-D layer: the sech term times "
                           "1 + amplitude p(x), p a 'cosine' mode, a 'random' field (unit "
                           "variance) or a 'gaussian' spot exp(-(x - x_c)^2/ell^2)",
                           check="choice", choices=("none", "cosine", "random", "gaussian"))
    amplitude: float = option(0.0, "epsilon", "1", "eq:x_init", "relative amplitude of p(x) (refused "
                          "where 1 + amplitude p(x) < 0 on the mesh)", check="nonnegative")
    wavenumber: float = option(6.283185307179586, "k_x", "rad/m", "-",
                           "cosine perturbation: p(x) = cos(k_x (x - x_c))")
    center: float = option(math.nan, "x_c", "m", "-", "cosine and gaussian perturbations: x of "
                       "the crest or spot, from the left end (nan: not set, the middle W/2; 0 "
                       "puts a spot on a traction-free end, the mirror image of a layer twice "
                       "as long with the spot in its middle)", check="vft", bounds="[0, 1e4]")
    seed: int = option(0, "-", "-", "-", "random perturbation: seed of its Fourier coefficients",
                   bounds=f"[0, {2**63 - 1}]", why="a seed is a 64-bit integer (TOML's range)")
    correlation_length: float = option(0.1, "ell", "m", "-", "random perturbation: correlation "
                                   "length of its Gaussian covariance exp(-dx^2/ell^2) (at most "
                                   "10 W; refused if it needs more than 1e5 Fourier modes on W); "
                                   "gaussian: the spot's half-width ell")

    def __post_init__(self):
        validate_fields(self)

    def profile(self, y, L: float, modulation=1.0):
        """chi(y, 0) = chibar + chip sech(k y / L) (eq:x_init); on a 2-D layer the sech term
        times modulation = 1 + amplitude p(x) (fem_gouge.layer)."""
        return self.chibar + self.chip * modulation / np.cosh(self.k * np.asarray(y) / L)


@dataclass(frozen=True)
class MeshOptions:
    L: float = option(1.0, "L", "m", "eq:sdot2", "half-width of the layer: y in [-L, L]",
                  bounds=f"(0, {LENGTH_MAX}]", why=LENGTH_WHY)
    h_min: float = option(2e-3, "h_min", "m", "-", "finest cell size, in the fine zone around y = 0 "
                      "(h_min <= h_max <= L)", bounds=f"(0, {LENGTH_MAX}]",
                      why="a cell is at most L")
    h_max: float = option(2e-2, "h_max", "m", "-", "coarsest cell size, far from the band",
                      bounds=f"(0, {LENGTH_MAX}]", why="a cell is at most L")
    fine_width: float = option(0.3, "fine_width", "m", "-",
                           "half-width of the zone |y| < fine_width meshed at h_min (< L)",
                           bounds=f"(0, {LENGTH_MAX})", why="the fine zone lies inside the layer")
    W: float = option(0.5, "W", "m", "-", "2-D layer: length along the slip direction, x in [0, W]",
                  bounds=f"(0, {LENGTH_MAX}]", why="a layer longer than 10 km is a fault, not a "
                                                   "sample")
    nx: int = option(0, "n_x", "-", "-", "2-D layer: cells along x of a structured (extruded) mesh; "
                 "0: unstructured isotropic cells (unless columns)", bounds="[0, 1e5]",
                 why="2-D meshes are refused above 2e7 cells")
    columns: bool = option(False, "-", "-", "-", "2-D layer: a structured mesh in columns h_min "
                       "wide, nx = round(W / h_min), so it follows W and h_min (not with nx > 0)",
                       check="any")
    cell_type: str = option("triangle", "-", "-", "-", "2-D layer: 'triangle' or 'quadrilateral'",
                        check="choice", choices=("triangle", "quadrilateral"))
    ends: str = option("free", "-", "-", "-", "2-D elastic layer: its ends x = 0 and W "
                   "'free' (traction-free) or 'periodic' (x = W the same points as x = 0)",
                   check="choice", choices=("free", "periodic"))
    msh_file: str | None = option(None, "-", "-", "-", "a user's gmsh .msh file instead of the built-in "
                              "mesh (empty: none); 1-D for kind 'band', 2-D for 'layer'",
                              check="any", suffix=".msh")

    def __post_init__(self):
        validate_fields(self)
        if self.columns and self.nx:
            raise ParameterError(f"columns = true and nx = {self.nx}: both set the cells along x; "
                                 "give one (columns: nx = round(W / h_min))")
        if self.msh_file is not None:
            return            # the grading options are not used; the file must span [-L, L]
        if self.h_min > self.h_max:
            raise ParameterError(f"h_min = {self.h_min!r} must not exceed h_max = {self.h_max!r}")
        if self.h_max > self.L:
            raise ParameterError(f"h_max = {self.h_max!r} must not exceed L = {self.L!r}: a cell "
                                 "larger than the half-width")
        if self.fine_width >= self.L:
            raise ParameterError(f"fine_width = {self.fine_width!r} must be smaller than L = "
                                 f"{self.L!r}: the fine zone |y| < fine_width lies inside the layer")


@dataclass(frozen=True)
class SolverOptions:
    integrator: str = option("ndf", "-", "-", "-", "'ndf' (variable-order NDF, orders 1-5), 'bdf' "
                         "(variable-order BDF, 1-5), 'bdf2' (BDF, 1-2) or 'euler' (backward "
                         "Euler)", check="choice", choices=tuple(METHODS))
    rtol: float = option(1e-6, "-", "1", "-", "relative local error per time step (chi: error in 1/chi)",
                     bounds="[1e-12, 0.1]",
                     why="above 10 % per step the error control controls nothing",
                     why_lo="below 1e-12 the error estimate is round-off and the steps shrink to "
                            "dt_min")
    dt_initial_strain: float = option(1e-4, "-", "1", "-", "first step, as strain gdot dt (the first "
                                  "step is the smaller of it and dt_max_strain)",
                                  bounds="(0, 1]", why=STRAIN_STEP_WHY)
    dt_max_strain: float = option(5e-3, "-", "1", "-", "largest step, as strain gdot dt",
                              bounds="(0, 1]", why=STRAIN_STEP_WHY)
    dt_min: float = option(1e-12, "-", "s", "-", "step floor: below it the run stops with an error")
    fixed_dt: bool = option(False, "-", "-", "-", "constant dt = min(dt_initial_strain, dt_max_strain)"
                        "/gdot, no error control",
                        check="any")
    newton_rtol: float = option(1e-10, "-", "1", "-", "fixed_dt: Newton's relative accuracy (adaptive "
                            "steps: a fraction of rtol)", bounds="(0, 1e-2]",
                            why="a looser Newton leaves errors larger than any fixed step's")
    newton_max_it: int = option(30, "-", "-", "-", "Newton iteration limit of a full Newton solve "
                            "(fixed_dt, and the last resort of an adaptive step, whose simplified "
                            "Newton gets 4)", bounds="[1, 1000]",
                            why="a Newton iteration that has not converged in 1000 steps will not")
    linear_solver: str = option("lu", "-", "-", "-", "'lu' (MUMPS) or 'krylov'", check="choice",
                            choices=("lu", "krylov"))

    def __post_init__(self):
        validate_fields(self)

    def stepper_options(self, gdot: float) -> StepperOptions:
        """The time stepper's settings (fem_gouge.stepping), steps given as strains at gdot."""
        return StepperOptions(method=self.integrator, rtol=self.rtol,
                              dt_initial=self.dt_initial_strain / gdot,
                              dt_max=self.dt_max_strain / gdot, dt_min=self.dt_min,
                              fixed=self.fixed_dt, newton_rtol=self.newton_rtol,
                              newton_max_it=self.newton_max_it)

    def newton_options(self):
        """The band solver's Newton settings (fem_gouge.solver.NewtonOptions)."""
        from .solver import NewtonOptions      # PETSc: only band and layer runs need it
        return NewtonOptions(rtol=self.newton_rtol, max_it=self.newton_max_it,
                             linear_solver=self.linear_solver)


@dataclass(frozen=True)
class OutputOptions:
    output_every: int = option(10, "-", "-", "-", "write fields every N accepted steps (0: only at "
                           "output_strains)", bounds=f"[0, {COUNT_MAX}]",
                           why="no run takes 1e9 steps")
    output_strains: tuple = option((), "-", "1", "-", "also write fields at these strains (a list, "
                               "sorted and without repeats)",
                               bounds=f"(0, {STRAIN_MAX}]", why=STRAIN_WHY)
    profiles: tuple = option((), "-", "1", "-", "write profiles/strain_<value>.csv at these strains "
                         "(those past end_strain are skipped)",
                         bounds=f"(0, {STRAIN_MAX}]", why=STRAIN_WHY)
    plots: bool = option(False, "-", "-", "-", "draw the PNG figures at the end of the run "
                         "(`run --plots`; or afterwards: `fem-gouge plot DIR`)", check="any")
    checkpoint_every: int = option(0, "-", "-", "-", "write a checkpoint every N accepted steps (0: "
                               "only when interrupted)", bounds=f"[0, {COUNT_MAX}]",
                               why="no run takes 1e9 steps")

    def __post_init__(self):
        validate_fields(self)
        files = {}
        for s in self.profiles:
            other = files.setdefault(f"{s:g}", s)
            if other != s:
                raise ParameterError(f"profiles {other!r} and {s!r} would both write "
                                     f"profiles/strain_{s:g}.csv; give one of them")


GROUPS = {"params": Params, "loading": Loading, "initial": InitialChi, "mesh": MeshOptions,
          "solver": SolverOptions, "output": OutputOptions}


@dataclass(frozen=True)
class Scenario:
    name: str
    kind: str
    description: str = ""
    params: Params = field(default_factory=Params)
    loading: Loading = field(default_factory=Loading)
    initial: InitialChi = field(default_factory=InitialChi)
    mesh: MeshOptions = field(default_factory=MeshOptions)
    solver: SolverOptions = field(default_factory=SolverOptions)
    output: OutputOptions = field(default_factory=OutputOptions)

    def __post_init__(self):
        check_name(self.name)
        if not isinstance(self.kind, str) or self.kind not in KINDS:
            raise ParameterError(f"kind = {self.kind!r}: expected one of {', '.join(KINDS)}")
        if not isinstance(self.description, str) or len(self.description) > MAX_DESCRIPTION:
            raise ParameterError(f"description: expected a string of at most {MAX_DESCRIPTION} "
                                 "characters")
        for group, cls in GROUPS.items():
            if not isinstance(getattr(self, group), cls):
                raise ParameterError(f"{group}: expected a {cls.__name__}, not "
                                     f"{type(getattr(self, group)).__name__}")
        self._check_across_groups()

    @property
    def dim(self) -> int:
        """The spatial dimension of the problem: 0 (homogeneous, no mesh), 1 (band), 2 (layer)."""
        return KINDS[self.kind]

    def stepper_options(self) -> StepperOptions:
        """The time stepper's settings, from the [solver] table at this scenario's gdot."""
        return self.solver.stepper_options(self.loading.gdot)

    def _check_across_groups(self):
        ini, P = self.initial, self.params
        peak = ini.chibar if self.dim == 0 else ini.chibar + ini.chip
        what = "chibar" if self.dim == 0 else "chibar + chip"
        if not peak < P.chi_hat0:
            raise ParameterError(
                f"{what} = {peak:g} is not below chi_hat0 = {P.chi_hat0:g}: chi relaxes towards "
                "chi_hat0, so a gouge starting at or above it only compacts, with no strain "
                "softening and no shear band (lower chibar or chip, or raise chi_hat0; see "
                "docs/model.md)")
        if self.dim == 2 and ini.perturbation == "random" \
                and ini.correlation_length > MAX_CORRELATION * self.mesh.W:
            raise ParameterError(
                f"correlation_length = {ini.correlation_length:g} m exceeds {MAX_CORRELATION:g} W "
                f"= {MAX_CORRELATION * self.mesh.W:g} m: the spectrum of the random p(x) "
                "underflows (every mode's amplitude exp(-(pi m ell / W)^2 / 8) is 0); over the "
                "layer such a field is a smooth tilt, not a random one")
        if self.dim == 2 and not math.isnan(ini.center) and ini.center > self.mesh.W:
            raise ParameterError(f"center = {ini.center:g} m lies beyond the layer's end W = "
                                 f"{self.mesh.W:g} m")
        if self.mesh.ends == "periodic":
            self._check_periodic()
        sol, g = self.solver, self.loading.gdot
        if not math.isfinite(self.loading.end_strain / g):
            raise ParameterError(f"gdot = {g!r}: the run time end_strain/gdot overflows")
        # the steps land on every output strain (runner.milestone_strains) and on end_strain:
        # each landing step must be a step the stepper can take
        end = self.loading.end_strain
        marks = sorted(s for s in set(self.output.profiles) | set(self.output.output_strains)
                       if s < end) + [end]
        t_prev, s_prev = 0.0, None
        for s in marks:
            t = s / g
            if not t - t_prev > max(sol.dt_min, MIN_LANDING * t):
                where = "the start" if s_prev is None else f"strain {s_prev!r}"
                what = "end_strain" if s == end else "output strain (profiles, output_strains)"
                raise ParameterError(
                    f"{what} {s!r} is too close to {where}: the step to it, {t - t_prev:.3g} s, "
                    f"would be below dt_min = {sol.dt_min:g} s (or {MIN_LANDING:g} of the time); "
                    "drop it or move it")
            t_prev, s_prev = t, s

    def _check_periodic(self):
        """ends = 'periodic' is for the elastic layer, with a periodic initial perturbation."""
        if self.kind != "elastic-layer":
            raise ParameterError(f"ends = 'periodic': only for kind 'elastic-layer', not "
                                 f"{self.kind!r} (its ends carry no stress field)")
        ini, W = self.initial, self.mesh.W
        if ini.perturbation == "cosine" and ini.amplitude > 0:
            periods = ini.wavenumber * W / (2.0 * math.pi)
            if abs(periods - round(periods)) > 1e-9 * max(1.0, periods):
                raise ParameterError(
                    f"wavenumber = {ini.wavenumber:g} rad/m: with ends = 'periodic' the cosine "
                    f"must fit the layer, a multiple of 2 pi / W = {2 * math.pi / W:g} rad/m "
                    f"({periods:.4g} periods on W = {W:g} m)")

    def with_options(self, **changes) -> "Scenario":
        """A copy with options changed by their (unique) names, validated."""
        grouped: dict[str, dict] = {}
        for name, value in changes.items():
            group = OPTION_GROUP.get(name)
            if group is None:
                raise ParameterError(f"unknown option {name!r} (see `fem-gouge show {self.name}`)")
            grouped.setdefault(group, {})[name] = value
        return dataclasses.replace(self, **{g: _build(GROUPS[g], getattr(self, g), kw)
                                            for g, kw in grouped.items()})

    def options(self) -> dict:
        """All options as {name: value}, for summary.json."""
        return {f.name: getattr(getattr(self, g), f.name) for g, cls in GROUPS.items()
                for f in fields(cls)}


def check_name(name):
    """A scenario name names an output directory (results/<name>): a plain name, never a path."""
    if not isinstance(name, str) or not NAME_RE.fullmatch(name) or ".." in name:
        shown = name[:80] if isinstance(name, str) else name
        raise ParameterError(f"name = {shown!r}: a scenario name is 1-64 letters, digits, '.', "
                             "'_' or '-', starting with a letter or digit, without '..' (it "
                             "names the output directory results/<name>)")


OPTION_GROUP = {}
for _g, _cls in GROUPS.items():
    for _f in fields(_cls):
        assert _f.name not in OPTION_GROUP, f"option name {_f.name} is not unique"
        OPTION_GROUP[_f.name] = _g


def option_field(name: str) -> dataclasses.Field:
    """The dataclass field of option `name`; ParameterError if there is none."""
    group = OPTION_GROUP.get(name) if isinstance(name, str) else None
    if group is None:
        raise ParameterError(f"unknown option {name!r}")
    return next(f for f in fields(GROUPS[group]) if f.name == name)


def _build(cls, base, changes: dict):
    try:
        return dataclasses.replace(base, **changes)      # validated by cls.__post_init__
    except TypeError as exc:  # an unknown keyword
        raise ParameterError(str(exc)) from None


_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def parse_overrides(items) -> dict:
    """{name: value} from command-line items 'name=value' (--set), each value parsed by
    parse_value."""
    overrides = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ParameterError(f"--set {item!r}: expected name=value")
        overrides[name.strip()] = parse_value(name.strip(), value.strip())
    return overrides


def parse_value(name: str, text: str):
    """Parse a --set value by the type of option `name` (the value is validated when it is set).

    Numbers as Python writes them; integers also as 1e3; booleans true/false, yes/no, on/off,
    1/0; lists as comma-separated numbers (optionally in brackets; one number is a list of one;
    empty: no values); strings as they are (the text 'none' is the string 'none', which is a
    choice of `perturbation`); msh_file: empty text for no file."""
    f = option_field(name)
    if not isinstance(text, str):
        raise ParameterError(f"{name} = {text!r}: expected text to parse")
    kind, t = field_kind(f), text.strip()
    if kind == "float":
        try:
            return float(t)
        except ValueError:
            raise ParameterError(f"{name} = {text!r}: expected float (a number)") from None
    if kind == "int":
        try:
            return int(t)
        except ValueError:
            pass
        try:
            x = float(t)
        except ValueError:
            x = math.nan
        if x.is_integer():
            return int(x)
        raise ParameterError(f"{name} = {text!r}: expected int (a whole number)")
    if kind == "bool":
        if t.lower() in _TRUE:
            return True
        if t.lower() in _FALSE:
            return False
        raise ParameterError(f"{name} = {text!r}: expected bool (true or false)")
    if kind == "tuple":
        inner = t[1:-1] if len(t) >= 2 and (t[0], t[-1]) in (("[", "]"), ("(", ")")) else t
        parts = [x.strip() for x in inner.split(",")]
        if len(parts) > MAX_LIST:
            raise ParameterError(f"{name}: {len(parts)} values; at most {MAX_LIST}")
        try:
            return tuple(float(x) for x in parts if x)
        except ValueError:
            raise ParameterError(f"{name} = {text!r}: expected tuple (comma-separated numbers, "
                                 "e.g. 0.1,0.2)") from None
    if kind == "file":
        return t or None
    return t


def builtin_dir() -> Path:
    return Path(str(resources.files("fem_gouge") / "scenarios"))


def builtin_names() -> list[str]:
    return sorted(p.stem for p in builtin_dir().glob("*.toml"))


def load(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file by path.  A bare name (no '/', no
    .toml suffix) is a built-in one if there is one of that name, else a file of that name."""
    if not isinstance(name_or_path, (str, Path)):
        raise ParameterError(f"scenario {name_or_path!r}: expected a built-in name or a file path")
    text = str(name_or_path)
    if not text or "\x00" in text or len(text) > 4096:
        raise ParameterError(f"scenario {text[:80]!r}: not a scenario name or file path")
    bare = isinstance(name_or_path, str) and "/" not in text and not text.endswith(".toml")
    if bare and text in builtin_names():
        path = builtin_dir() / f"{text}.toml"
    else:
        path = Path(text)
        if bare and not _lexists(path):
            raise ParameterError(f"unknown scenario {text!r}; built-in: "
                                 f"{', '.join(builtin_names())}")
    return from_dict(_read_toml(path), source=str(path))


def _lexists(path: Path) -> bool:
    try:
        path.lstat()
    except OSError:
        return False
    return True


def _read_toml(path: Path) -> dict:
    """The TOML document of a scenario file; ParameterError for anything but a readable, regular
    UTF-8 text file of at most MAX_FILE_BYTES with valid TOML in it."""
    try:
        # O_NONBLOCK: a FIFO opens at once (and is refused below) instead of waiting for a writer
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise ParameterError(f"scenario file {path} does not exist") from None
    except OSError as exc:
        raise ParameterError(f"scenario file {path}: cannot open it ({exc.strerror or exc})") \
            from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ParameterError(f"scenario file {path} is a directory, not a TOML file")
        if not stat.S_ISREG(st.st_mode):
            raise ParameterError(f"scenario file {path} is not a regular file")
        if st.st_size > MAX_FILE_BYTES:
            raise ParameterError(f"scenario file {path} has {st.st_size} bytes; a scenario file "
                                 f"has at most {MAX_FILE_BYTES}")
        with os.fdopen(os.dup(fd), "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ParameterError(f"scenario file {path}: cannot read it ({exc.strerror or exc})") \
            from None
    finally:
        os.close(fd)
    if len(raw) > MAX_FILE_BYTES:
        raise ParameterError(f"scenario file {path} has more than {MAX_FILE_BYTES} bytes")
    if b"\x00" in raw:
        raise ParameterError(f"scenario file {path} is a binary file, not TOML text")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"scenario file {path} is not UTF-8 text (byte {exc.start})") \
            from None
    if not text.strip():
        raise ParameterError(f"scenario file {path} is empty; it needs at least name and kind")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ParameterError(f"{path}: not valid TOML: nested too deeply") from None


def from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """A Scenario from a parsed scenario document {name, kind, description, table: {...}}."""
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: expected a table of name, kind and option tables, not "
                             f"{type(data).__name__}")
    data = dict(data)
    try:
        name, kind = data.pop("name"), data.pop("kind")
    except KeyError as exc:
        raise ParameterError(f"{source}: missing key {exc.args[0]!r}") from None
    try:
        check_name(name)
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from None
    if not isinstance(kind, str) or kind not in KINDS:
        raise ParameterError(f"{source}: kind = {kind!r}: expected one of {', '.join(KINDS)}")
    description = data.pop("description", "")
    groups = {}
    for table, values in data.items():
        cls = GROUPS.get(table)
        if cls is None:
            raise ParameterError(f"{source}: unknown table or key {table!r}; expected "
                                 f"name, kind, description or one of [{'], ['.join(GROUPS)}]")
        if not isinstance(values, dict):
            raise ParameterError(f"{source}: {table} = {_short(values)}: expected a table "
                                 f"[{table}] of options")
        known = [f.name for f in fields(cls)]
        for key in values:
            if key not in known:
                raise ParameterError(f"{source}: [{table}] unknown key {key!r}; expected one of "
                                     f"{', '.join(known)}")
        try:
            groups[table] = _build(cls, cls(), dict(values))
        except ParameterError as exc:
            raise ParameterError(f"{source}: [{table}] {exc}") from None
    try:
        return Scenario(name=name, kind=kind, description=description, **groups)
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from None


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def to_options(scn: Scenario) -> dict:
    """A Scenario as plain data (JSON-able): name, kind, description and every option."""
    return {"name": scn.name, "kind": scn.kind, "description": scn.description,
            "options": scn.options()}


def from_options(data: dict) -> Scenario:
    """The inverse of to_options (lists of the JSON form become tuples)."""
    if not isinstance(data, dict) or not isinstance(data.get("options"), dict) \
            or "name" not in data or "kind" not in data:
        raise ParameterError("a scenario record needs name, kind and a table of options "
                             f"(got {_short(data)})")
    if not all(isinstance(k, str) for k in data["options"]):
        raise ParameterError("a scenario record's options must be named by strings")
    options = {k: tuple(v) if isinstance(v, list) else v for k, v in data["options"].items()}
    base = Scenario(name=data["name"], kind=data["kind"],
                    description=data.get("description", ""))
    return base.with_options(**options)
