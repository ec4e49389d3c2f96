"""Physical parameters of the STZ model with grain fragmentation, SI units.

Defaults are the paper's Sec. VIII text (p = 25 MPa, s0 = 15 MPa), not its Table I, which swaps
the two rows (see docs/model.md).  Each field carries its symbol, unit and the equation it enters.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import re
from dataclasses import dataclass, field, fields


class ParameterError(ValueError):
    """A parameter, scenario option or input file is wrong; the message names which and why."""


_BOUNDS = re.compile(r"^\s*([\[(])\s*([^,\s]+)\s*,\s*([^,\s]+)\s*([\])])\s*$")


def _bound(text: str):
    try:
        return int(text)             # exact, for integer options
    except ValueError:
        return float(text)


def _parse_bounds(text: str) -> dict:
    """'(0, 0.1]' -> lo, hi (ints or floats, +-inf allowed), whether each end is open, and the
    texts for messages."""
    m = _BOUNDS.match(text)
    if m is None:
        raise ValueError(f"bad bounds {text!r}: expected e.g. '(0, 0.1]'")
    lo, hi = _bound(m.group(2)), _bound(m.group(3))
    if not lo <= hi:
        raise ValueError(f"bad bounds {text!r}: lower above upper")
    return dict(lo=lo, hi=hi, lo_open=m.group(1) == "(", hi_open=m.group(4) == ")",
                range=f"{m.group(1)}{m.group(2)}, {m.group(3)}{m.group(4)}",
                lo_text=m.group(2), hi_text=m.group(3))


_DEFAULT_BOUNDS = {"positive": "(0, inf)", "nonnegative": "[0, inf)"}
MAX_LIST = 1000          # values in a list option (profiles, output_strains)


def option(default, symbol, unit, eq, doc, check="positive", choices=None, bounds=None, why="",
       why_lo="", suffix=None):
    """A documented field.

    check: 'positive' (the default: bounds '(0, inf)'), 'nonnegative' ('[0, inf)'), 'bounds'
    (implied by giving bounds), 'vft' (NaN: not set; otherwise within bounds), 'choice' (one of
    `choices`) or 'any' (type only: bools, and file names with the extension `suffix`).
    bounds: an interval '(lo, hi]' with ( ) open and [ ] closed ends, inf allowed; it applies
    to every element of a list option.  why, why_lo: the reason for the upper and the lower
    bound, given in the error message of a value beyond it (a lower bound of 0 needs none)."""
    if bounds is not None and check in _DEFAULT_BOUNDS:
        check = "bounds"
    if bounds is None and check in _DEFAULT_BOUNDS:
        bounds = _DEFAULT_BOUNDS[check]
    meta = dict(symbol=symbol, unit=unit, eq=eq, doc=doc, check=check, choices=choices, why=why,
                why_lo=why_lo, suffix=suffix)
    if bounds is not None:
        meta.update(_parse_bounds(bounds))
    elif check in ("bounds", "vft"):
        raise ValueError(f"check={check!r} needs bounds")
    return field(default=default, metadata=meta)


STRESS_MAX = "1e10"        # Pa: 10 GPa, ten times the pressure at the base of the crust
MODULUS_MAX = "1e13"       # Pa: ten times diamond's moduli
CHI_WHY = ("chi is in units of eps_Z a^3 (eq:Lambda_eq: the STZ density 2 exp(-1/chi)); at "
           "chi >= 1 the STZs are no longer dilute and the theory does not apply")


@dataclass(frozen=True)
class Params:
    """Material constants and model options (Sec. IV-IX of Lieou, Elbanna & Carlson)."""

    p: float = option(25e6, "p", "Pa", "tau(a), eq:chidot2", "confining pressure",
                  bounds=f"(0, {STRESS_MAX}]", why="a pressure above 10 GPa is no fault gouge")
    s0: float = option(15e6, "s_0", "Pa", "eq:Gamma, eq:m_eq", "minimum flow stress",
                   bounds=f"(0, {STRESS_MAX}]", why="a stress above 10 GPa is no fault gouge")
    E: float = option(70e9, "E", "Pa", "p_th(a)", "Young modulus of a grain",
                  bounds=f"(0, {MODULUS_MAX}]", why="no solid is ten times stiffer than diamond")
    G: float = option(110e6, "G", "Pa", "eq:sdot", "aggregate shear modulus",
                  bounds=f"(0, {MODULUS_MAX}]", why="no solid is ten times stiffer than diamond")
    gamma_G: float = option(1.0, "gamma_G", "J/m^2", "eq:adot1, eq:U_G", "surface energy per unit area",
                        bounds="(0, 1e4]",
                        why="surface energies of solids are 0.1-10 J/m^2, rock fracture energies "
                            "at most ~1e3 J/m^2")
    rho_G: float = option(1600.0, "rho_G", "kg/m^3", "tau(a)", "material density of a grain",
                      bounds="(0, 1e5]", why="the densest solid (osmium) has 2.3e4 kg/m^3")
    kappa0: float = option(0.1, "kappa_0", "1", "kappa(a)", "intrinsic breakage rate (0: no breakage)",
                       bounds="[0, 1]",
                       why="kappa = kappa0 exp(-p_th/p) is the fraction of the plastic work that "
                           "breaks grains; the chi equation has the factor 1 - kappa",
                       why_lo="a negative breakage rate would grow the grains")
    R0: float = option(0.01, "R_0", "1", "C(s) = R_0, Sec. VIII", "STZ transition rate factor")
    c0: float = option(0.01, "c_0", "1", "eq:chidot", "effective volume expansion coefficient")
    chi_hat0: float = option(0.12, "chi_hat_0", "1", "eq:chidot, eq:vft", "steady-state compactivity",
                         bounds="(0, 1)", why=CHI_WHY)
    eps0: float = option(1.5, "epsilon_0", "1", "eq:D_pl", "plastic core volume per STZ / grain volume")
    eps_Z: float = option(0.5, "epsilon_Z", "1", "eq:Lambda_eq", "excess volume per STZ / grain volume",
                      bounds="(0, 1)", why="the excess free volume of an STZ is a fraction of a "
                                           "grain's volume")
    D0: float = option(1.0, "D_0", "1", "eq:chidot2", "compactivity diffusion number (0: none)",
                   check="nonnegative")
    a0: float = option(1e-4, "a_0", "m", "eq:x_init", "initial grain size", bounds="(0, 0.1]",
                   why="grains over 10 cm are boulders, not a gouge a continuum theory describes")
    rho: float = option(0.0, "rho", "1", "eq:m_eq", "thermal noise strength (needs T_law='tanh')",
                    check="nonnegative")
    T_law: str = option("unity", "T(s)", "-", "eq:Ts",
                    "'unity': T = 1 (the paper's choice); 'tanh': T = tanh(A eps0 s/(p eps_Z chi))",
                    check="choice", choices=("unity", "tanh"))
    breakage_exponent: str = option("p_th", "-", "-", "eq:chidot2",
                                "breakage factor in the chi equation: 'p_th' = exp(-p_th/p) as in "
                                "eq:chidot and eq:adot3; 'printed' = exp(-gamma_G/(p a)) as printed "
                                "in eq:chidot2", check="choice", choices=("p_th", "printed"))
    closure: str = option("quasi-stationary", "-", "-", "eq:Lambda, eq:m",
                      "STZ closure: 'quasi-stationary' (the paper's: Lambda = 2 exp(-1/chi), "
                      "m = m_eq) or 'transient' (Lambda and m unknowns obeying eq:Lambda, eq:m)",
                      check="choice", choices=("quasi-stationary", "transient"))
    Lambda_eq_law: str = option("approximate", "Lambda_eq", "-", "eq:Lambda_eq",
                            "closure='transient': 'approximate' (the paper's 2 exp(-1/chi)) or "
                            "'exact' (exp(-1/chi + psi - m psi') = 2 exp(-1/chi)/sqrt(1 - m^2))",
                            check="choice", choices=("approximate", "exact"))
    stz_time_factor: float = option(1.0, "-", "1", "eq:Lambda, eq:m",
                                "closure='transient': multiplies tau in eq:Lambda and eq:m only "
                                "(1: the paper's; smaller values approach the quasi-stationary "
                                "closure, for verification)", bounds="(0, 1e3]",
                                why="the STZ time is the grains' inertial time; 1e3 times it is "
                                    "no longer a fast variable")
    chi_hat_law: str = option("constant", "chi_hat(q)", "-", "eq:vft",
                          "'constant': chi_hat = chi_hat0 (rate-strengthening, the paper's); "
                          "'vft': invert eq:vft with the vft_* constants", check="choice",
                          choices=("constant", "vft"))
    vft_q0: float = option(math.nan, "q_0", "1", "eq:vft", "VFT rate prefactor (no paper value; "
                       "nan: not set)", check="vft", bounds="(0, inf)")
    vft_A: float = option(math.nan, "A", "1", "eq:vft", "VFT activation constant (no paper value; "
                      "nan: not set)", check="vft", bounds="(0, inf)")
    vft_chi_hat1: float = option(math.nan, "chi_hat_1", "1", "eq:vft", "alpha_eff amplitude (nan: "
                             "not set)", check="vft", bounds="[0, inf)")
    vft_b: float = option(math.nan, "b", "1", "eq:vft", "alpha_eff decay constant (nan: not set)",
                      check="vft", bounds="[0, inf)")
    vft_chi_hatA: float = option(math.nan, "chi_hat_A", "1", "eq:vft", "alpha_eff decay scale (nan: "
                             "not set)", check="vft", bounds="(0, 1)", why=CHI_WHY)

    def __post_init__(self):
        validate_fields(self)
        if self.rho > 0 and self.T_law == "unity":
            raise ParameterError(
                "rho > 0 needs T_law='tanh': with T = 1 the factor T - m_eq stays positive at s = 0, "
                "so the gouge would flow without stress (see docs/model.md)")
        if self.closure == "quasi-stationary":
            for name, default in (("Lambda_eq_law", "approximate"), ("stz_time_factor", 1.0)):
                if getattr(self, name) != default:
                    raise ParameterError(
                        f"{name} = {getattr(self, name)!r} needs closure='transient': the "
                        "quasi-stationary closure has no STZ time and uses the paper's "
                        "Lambda = 2 exp(-1/chi) (see docs/model.md)")
        if self.chi_hat_law == "vft":
            missing = [n for n in VFT_FIELDS if not math.isfinite(getattr(self, n))]
            if missing:
                raise ParameterError(f"chi_hat_law='vft' needs {', '.join(missing)}: the paper gives "
                                     "no values for them")
            if self.vft_chi_hatA <= self.chi_hat0:
                raise ParameterError(f"vft_chi_hatA = {self.vft_chi_hatA!r} must exceed chi_hat0 = "
                                     f"{self.chi_hat0!r}: eq:vft is inverted for chi_hat between "
                                     "them")

    def replace(self, **changes) -> "Params":
        return dataclasses.replace(self, **changes)


VFT_FIELDS = ("vft_q0", "vft_A", "vft_chi_hat1", "vft_b", "vft_chi_hatA")


def field_kind(f: dataclasses.Field) -> str:
    """'float', 'int', 'bool', 'str', 'tuple' (a list of numbers) or 'file' (a path or None)."""
    kind = str(f.type).replace(" ", "")
    if kind in ("str|None", "None|str", "Optional[str]"):
        return "file"
    return kind


def _why(f: dataclasses.Field, end: str) -> str:
    """' (doc: range ...; reason)' for a value beyond the `end` ('lo' or 'hi') bound."""
    meta = f.metadata
    unit = meta.get("unit", "")
    unit = f" {unit}" if unit not in ("", "-", "1") else ""
    text = f"{meta.get('doc', '')}: range {meta['range']}{unit}"
    reason = meta.get("why_lo" if end == "lo" else "why")
    if reason:
        text += f"; {reason}"
    return f" ({text})"


def _number(f: dataclasses.Field, value, wants_int: bool, shown=None):
    """value as an int or float within the field's bounds; ParameterError otherwise.  shown: the
    whole value, for the message, when value is one element of a list."""
    name, meta = f.name, f.metadata
    if isinstance(value, bool) or not isinstance(value, numbers.Integral if wants_int
                                                  else numbers.Real):
        what = "an integer" if wants_int else "a number"
        if isinstance(value, (list, tuple)):
            what += ", not a list"
        elif isinstance(value, str):
            what += ", not a string"
        elif isinstance(value, bool):
            what += ", not true/false"
        raise ParameterError(f"{name} = {value if shown is None else shown!r}: expected {what}")
    try:
        value = int(value) if wants_int else float(value)
    except (OverflowError, ValueError):
        big = f"{str(value)[:12]}... ({len(str(value))} digits)" if shown is None else repr(shown)
        raise ParameterError(f"{name} = {big}: expected a finite number") from None
    shown = value if shown is None else shown
    if math.isnan(value) and meta.get("check") == "vft":
        return value                                 # not set
    if math.isnan(value) or math.isinf(value):
        raise ParameterError(f"{name} = {shown!r}: expected a finite number")
    lo, hi = meta["lo"], meta["hi"]
    which = "" if shown is value else f"{value!r} "        # the element of a list
    if value < lo or (meta["lo_open"] and value == lo):
        raise ParameterError(f"{name} = {shown!r}: {which}must be "
                             f"{'>' if meta['lo_open'] else '>='} {meta['lo_text']}{_why(f, 'lo')}")
    if value > hi or (meta["hi_open"] and value == hi):
        raise ParameterError(f"{name} = {shown!r}: {which}must be "
                             f"{'<' if meta['hi_open'] else '<='} {meta['hi_text']}{_why(f, 'hi')}")
    return value


def check_value(f: dataclasses.Field, value):
    """Validate one documented field of any options dataclass and return its canonical value
    (ints of float fields as floats, a list option as a sorted tuple without repeats, a single
    number as a list of one, an empty file name as None); raise ParameterError naming it."""
    check = f.metadata.get("check", "any")
    name = f.name
    kind = field_kind(f)
    if check == "choice":
        choices = f.metadata["choices"]
        if not isinstance(value, str) or value not in choices:
            hint = ""
            if isinstance(value, str) and value.lower() in [c.lower() for c in choices]:
                hint = " (choices are case-sensitive)"
            raise ParameterError(f"{name} = {value!r}: expected one of "
                                 f"{', '.join(map(str, choices))}{hint}")
        return value
    if kind == "file":
        if value is None or value == "":
            return None
        if not isinstance(value, str):
            raise ParameterError(f"{name} = {value!r}: expected a file name (a string)")
        if "\x00" in value or len(value) > 4096:
            raise ParameterError(f"{name} = {value[:80]!r}: not a usable file name")
        suffix = f.metadata.get("suffix")
        if suffix and not value.lower().endswith(suffix):
            raise ParameterError(f"{name} = {value!r}: expected a {suffix} file (or an empty value "
                                 "for none)")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise ParameterError(f"{name} = {value!r}: expected a string")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"{name} = {value!r}: expected true or false")
        return value
    if kind == "tuple":
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            value = (value,)                         # a single number is a list of one
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"{name} = {value!r}: expected a list of numbers")
        if len(value) > MAX_LIST:
            raise ParameterError(f"{name}: {len(value)} values; at most {MAX_LIST}")
        items = [_number(f, v, False, shown=value) for v in value]
        return tuple(sorted(set(items)))
    return _number(f, value, kind == "int")


def validate_fields(obj):
    """check_value every field of an options dataclass (frozen or not) and store the canonical
    values: call it from __post_init__."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        canonical = check_value(f, value)
        if canonical is not value:
            object.__setattr__(obj, f.name, canonical)


def value_range(f: dataclasses.Field) -> str:
    """The accepted values of a field, as text for `fem-gouge show` and error messages."""
    meta, kind = f.metadata, field_kind(f)
    if meta.get("check") == "choice":
        return " | ".join(meta["choices"])
    if kind == "bool":
        return "true | false"
    if kind == "file":
        return f"a {meta.get('suffix') or 'file'} name, or empty for none"
    if kind == "str" or "range" not in meta:
        return ""
    if kind == "tuple":
        return f"values in {meta['range']}, at most {MAX_LIST}"
    text = meta["range"]
    if kind == "int":
        text += ", an integer"
    if meta.get("check") == "vft":
        text += " or nan (not set)"
    return text


def describe(obj, range_in_doc: bool = True) -> list[dict]:
    """One dict per field of an options dataclass: name, value, symbol, unit, equation, doc and
    range (the accepted values).  range_in_doc: also append the range of numbers and lists to
    doc (for a display that prints doc but not range)."""
    out = []
    for f in fields(obj):
        d = dict(name=f.name, value=getattr(obj, f.name),
                 **{k: f.metadata.get(k, "") for k in ("symbol", "unit", "eq", "doc")})
        d["range"] = value_range(f)
        if range_in_doc and field_kind(f) in ("float", "int", "tuple") and d["range"]:
            d["doc"] = f"{d['doc']} (range {d['range']})"
        out.append(d)
    return out
