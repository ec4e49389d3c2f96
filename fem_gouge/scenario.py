"""Scenarios: what to run.  A scenario is a TOML file (the built-in ones are in
fem_gouge/scenarios/) with a name, a kind and option tables:

    name = "homogeneous-fast"
    kind = "homogeneous"          # homogeneous (0-D) | band (1-D) | layer (2-D)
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
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path

from .params import Params, ParameterError, _p, check_value
from .stepping import METHODS

KINDS = ("homogeneous", "band", "layer")


@dataclass(frozen=True)
class Loading:
    gdot: float = _p(0.1, "gdot", "1/s", "eq:sdot", "imposed total strain rate")
    s_init: float = _p(0.01, "s(0)", "Pa", "Sec. VIII", "initial shear stress", check="nonnegative")
    end_strain: float = _p(1.0, "gamma_end", "1", "-", "total strain gdot t at which the run stops")


@dataclass(frozen=True)
class InitialChi:
    chibar: float = _p(0.055, "chi_bar", "1", "eq:x_init", "background initial compactivity")
    chip: float = _p(0.0, "chi_p", "1", "eq:x_init", "amplitude of the sech perturbation",
                     check="nonnegative")
    k: float = _p(10.0, "k", "1", "eq:x_init", "perturbation sharpness: width L/k")
    perturbation: str = _p("none", "-", "-", "eq:x_init", "2-D layer: the sech term times "
                           "1 + amplitude p(x), p a 'cosine' mode or a 'random' field (unit "
                           "variance)",
                           check="choice", choices=("none", "cosine", "random"))
    amplitude: float = _p(0.0, "epsilon", "1", "eq:x_init", "relative amplitude of p(x)",
                          check="nonnegative")
    wavenumber: float = _p(6.283185307179586, "k_x", "rad/m", "-",
                           "cosine perturbation: p(x) = cos(k_x (x - W/2))")
    seed: int = _p(0, "-", "-", "-", "random perturbation: seed of its Fourier coefficients",
                   check="nonnegative")
    correlation_length: float = _p(0.1, "ell", "m", "-", "random perturbation: correlation "
                                   "length of its Gaussian covariance exp(-dx^2/ell^2)")


@dataclass(frozen=True)
class MeshOptions:
    L: float = _p(1.0, "L", "m", "eq:sdot2", "half-width of the layer: y in [-L, L]")
    h_min: float = _p(2e-3, "h_min", "m", "-", "finest cell size, in the fine zone around y = 0")
    h_max: float = _p(2e-2, "h_max", "m", "-", "coarsest cell size, far from the band")
    fine_width: float = _p(0.3, "fine_width", "m", "-",
                           "half-width of the zone |y| < fine_width meshed at h_min")
    W: float = _p(0.5, "W", "m", "-", "2-D layer: length along the slip direction, x in [0, W]")
    nx: int = _p(0, "n_x", "-", "-", "2-D layer: cells along x of a structured (extruded) mesh; "
                 "0: unstructured isotropic cells", check="nonnegative")
    cell_type: str = _p("triangle", "-", "-", "-", "2-D layer: 'triangle' or 'quadrilateral'",
                        check="choice", choices=("triangle", "quadrilateral"))
    msh_file: str | None = _p(None, "-", "-", "-", "a user's gmsh .msh file instead of the built-in "
                              "mesh", check="any")


@dataclass(frozen=True)
class SolverOptions:
    integrator: str = _p("ndf", "-", "-", "-", "'ndf' (variable-order NDF, orders 1-5), 'bdf' "
                         "(variable-order BDF, 1-5), 'bdf2' (BDF, 1-2) or 'euler' (backward "
                         "Euler)", check="choice", choices=tuple(METHODS))
    rtol: float = _p(1e-6, "-", "1", "-", "relative local error per time step (chi: error in 1/chi)")
    dt_initial_strain: float = _p(1e-4, "-", "1", "-", "first step, as strain gdot dt")
    dt_max_strain: float = _p(5e-3, "-", "1", "-", "largest step, as strain gdot dt")
    dt_min: float = _p(1e-12, "-", "s", "-", "step floor: below it the run stops with an error")
    fixed_dt: bool = _p(False, "-", "-", "-", "constant dt = min(dt_initial_strain, dt_max_strain)"
                        "/gdot, no error control",
                        check="any")
    newton_rtol: float = _p(1e-10, "-", "1", "-", "fixed_dt: Newton's relative accuracy (adaptive "
                            "steps: a fraction of rtol)")
    newton_max_it: int = _p(30, "-", "-", "-", "Newton iteration limit of a full Newton solve "
                            "(fixed_dt, and the last resort of an adaptive step, whose simplified "
                            "Newton gets 4)")
    linear_solver: str = _p("lu", "-", "-", "-", "'lu' (MUMPS) or 'krylov'", check="choice",
                            choices=("lu", "krylov"))


@dataclass(frozen=True)
class OutputOptions:
    output_every: int = _p(10, "-", "-", "-", "write fields every N accepted steps (0: only at "
                           "output_strains)", check="nonnegative")
    output_strains: tuple = _p((), "-", "1", "-", "also write fields at these strains", check="any")
    profiles: tuple = _p((), "-", "1", "-", "write profiles/strain_<value>.csv at these strains (those past "
                         "end_strain are skipped)",
                         check="any")
    plots: bool = _p(True, "-", "-", "-", "write PNG plots at the end of the run", check="any")
    checkpoint_every: int = _p(0, "-", "-", "-", "write a checkpoint every N accepted steps (0: "
                               "only when interrupted)", check="nonnegative")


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


OPTION_GROUP = {}
for _g, _cls in GROUPS.items():
    for _f in fields(_cls):
        assert _f.name not in OPTION_GROUP, f"option name {_f.name} is not unique"
        OPTION_GROUP[_f.name] = _g


def _build(cls, base, changes: dict):
    try:
        obj = dataclasses.replace(base, **changes)
    except TypeError as exc:  # an unknown keyword
        raise ParameterError(str(exc)) from None
    for f in fields(obj):
        check_value(f, getattr(obj, f.name))
    return obj


def parse_value(name: str, text: str):
    """Parse a --set value by the type of option `name`."""
    group = OPTION_GROUP.get(name)
    if group is None:
        raise ParameterError(f"unknown option {name!r}")
    f = next(f for f in fields(GROUPS[group]) if f.name == name)
    kind = str(f.type)
    try:
        if kind == "float":
            return float(text)
        if kind == "int":
            return int(text)
        if kind == "bool":
            if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError
            return text.lower() in ("true", "1", "yes")
        if kind == "tuple":
            return tuple(float(x) for x in text.split(",") if x.strip())
        if kind.startswith("str"):
            return None if text.lower() == "none" else text
    except ValueError:
        raise ParameterError(f"{name} = {text!r}: expected {kind}") from None
    return text


def builtin_dir() -> Path:
    return Path(str(resources.files("fem_gouge") / "scenarios"))


def builtin_names() -> list[str]:
    return sorted(p.stem for p in builtin_dir().glob("*.toml"))


def load(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file by path."""
    path = Path(name_or_path)
    if not (path.suffix == ".toml" or path.exists()):
        path = builtin_dir() / f"{name_or_path}.toml"
        if not path.exists():
            raise ParameterError(f"unknown scenario {str(name_or_path)!r}; built-in: "
                                 f"{', '.join(builtin_names())}")
    if not path.exists():
        raise ParameterError(f"scenario file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML: {exc}") from None
    return from_dict(data, source=str(path))


def from_dict(data: dict, source: str = "<dict>") -> Scenario:
    data = dict(data)
    try:
        name, kind = data.pop("name"), data.pop("kind")
    except KeyError as exc:
        raise ParameterError(f"{source}: missing key {exc.args[0]!r}") from None
    if kind not in KINDS:
        raise ParameterError(f"{source}: kind = {kind!r}: expected one of {', '.join(KINDS)}")
    description = data.pop("description", "")
    groups = {}
    for table, values in data.items():
        cls = GROUPS.get(table)
        if cls is None or not isinstance(values, dict):
            raise ParameterError(f"{source}: unknown table or key {table!r}; expected "
                                 f"name, kind, description or one of [{'], ['.join(GROUPS)}]")
        known = {f.name: f for f in fields(cls)}
        for key, value in values.items():
            if key not in known:
                raise ParameterError(f"{source}: [{table}] unknown key {key!r}; expected one of "
                                     f"{', '.join(known)}")
            if isinstance(value, list):
                values[key] = tuple(value)
            if str(known[key].type) == "float" and isinstance(value, int) and not isinstance(value, bool):
                values[key] = float(value)
        try:
            groups[table] = _build(cls, cls(), values)
        except ParameterError as exc:
            raise ParameterError(f"{source}: [{table}] {exc}") from None
    return Scenario(name=name, kind=kind, description=description, **groups)


def to_options(scn: Scenario) -> dict:
    """A Scenario as plain data (JSON-able): name, kind, description and every option."""
    return {"name": scn.name, "kind": scn.kind, "description": scn.description,
            "options": scn.options()}


def from_options(data: dict) -> Scenario:
    """The inverse of to_options."""
    options = {k: tuple(v) if isinstance(v, list) else v for k, v in data["options"].items()}
    return Scenario(name=data["name"], kind=data["kind"],
                    description=data.get("description", "")).with_options(**options)

