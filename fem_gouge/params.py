"""Physical parameters of the STZ model with grain fragmentation, SI units.

Defaults are the paper's Sec. VIII text (p = 25 MPa, s0 = 15 MPa), not its Table I, which swaps
the two rows (see docs/model.md).  Each field carries its symbol, unit and the equation it enters.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields


class ParameterError(ValueError):
    """A parameter, scenario option or input file is wrong; the message names which and why."""


def _p(default, symbol, unit, eq, doc, check="positive", choices=None):
    """A documented field.  check: 'positive', 'nonnegative', 'any' or 'choice'."""
    return field(default=default, metadata=dict(symbol=symbol, unit=unit, eq=eq, doc=doc,
                                                 check=check, choices=choices))


@dataclass(frozen=True)
class Params:
    """Material constants and model options (Sec. IV-IX of Lieou, Elbanna & Carlson)."""

    p: float = _p(25e6, "p", "Pa", "tau(a), eq:chidot2", "confining pressure")
    s0: float = _p(15e6, "s_0", "Pa", "eq:Gamma, eq:m_eq", "minimum flow stress")
    E: float = _p(70e9, "E", "Pa", "p_th(a)", "Young modulus of a grain")
    G: float = _p(110e6, "G", "Pa", "eq:sdot", "aggregate shear modulus")
    gamma_G: float = _p(1.0, "gamma_G", "J/m^2", "eq:adot1, eq:U_G", "surface energy per unit area")
    rho_G: float = _p(1600.0, "rho_G", "kg/m^3", "tau(a)", "material density of a grain")
    kappa0: float = _p(0.1, "kappa_0", "1", "kappa(a)", "intrinsic breakage rate (0: no breakage)",
                       check="nonnegative")
    R0: float = _p(0.01, "R_0", "1", "C(s) = R_0, Sec. VIII", "STZ transition rate factor")
    c0: float = _p(0.01, "c_0", "1", "eq:chidot", "effective volume expansion coefficient")
    chi_hat0: float = _p(0.12, "chi_hat_0", "1", "eq:chidot, eq:vft", "steady-state compactivity")
    eps0: float = _p(1.5, "epsilon_0", "1", "eq:D_pl", "plastic core volume per STZ / grain volume")
    eps_Z: float = _p(0.5, "epsilon_Z", "1", "eq:Lambda_eq", "excess volume per STZ / grain volume")
    D0: float = _p(1.0, "D_0", "1", "eq:chidot2", "compactivity diffusion number (0: none)",
                   check="nonnegative")
    a0: float = _p(1e-4, "a_0", "m", "eq:x_init", "initial grain size")
    rho: float = _p(0.0, "rho", "1", "eq:m_eq", "thermal noise strength (needs T_law='tanh')",
                    check="nonnegative")
    T_law: str = _p("unity", "T(s)", "-", "eq:Ts",
                    "'unity': T = 1 (the paper's choice); 'tanh': T = tanh(A eps0 s/(p eps_Z chi))",
                    check="choice", choices=("unity", "tanh"))
    breakage_exponent: str = _p("p_th", "-", "-", "eq:chidot2",
                                "breakage factor in the chi equation: 'p_th' = exp(-p_th/p) as in "
                                "eq:chidot and eq:adot3; 'printed' = exp(-gamma_G/(p a)) as printed "
                                "in eq:chidot2", check="choice", choices=("p_th", "printed"))
    chi_hat_law: str = _p("constant", "chi_hat(q)", "-", "eq:vft",
                          "'constant': chi_hat = chi_hat0 (rate-strengthening, the paper's); "
                          "'vft': invert eq:vft with the vft_* constants", check="choice",
                          choices=("constant", "vft"))
    vft_q0: float = _p(math.nan, "q_0", "1", "eq:vft", "VFT rate prefactor (no paper value)",
                       check="vft")
    vft_A: float = _p(math.nan, "A", "1", "eq:vft", "VFT activation constant (no paper value)",
                      check="vft")
    vft_chi_hat1: float = _p(math.nan, "chi_hat_1", "1", "eq:vft", "alpha_eff amplitude",
                             check="vft")
    vft_b: float = _p(math.nan, "b", "1", "eq:vft", "alpha_eff decay constant", check="vft")
    vft_chi_hatA: float = _p(math.nan, "chi_hat_A", "1", "eq:vft", "alpha_eff decay scale",
                             check="vft")

    def __post_init__(self):
        for f in fields(self):
            check_value(f, getattr(self, f.name))
        if self.rho > 0 and self.T_law == "unity":
            raise ParameterError(
                "rho > 0 needs T_law='tanh': with T = 1 the factor T - m_eq stays positive at s = 0, "
                "so the gouge would flow without stress (see docs/model.md)")
        if self.chi_hat_law == "vft":
            missing = [n for n in VFT_FIELDS if not math.isfinite(getattr(self, n))]
            if missing:
                raise ParameterError(f"chi_hat_law='vft' needs {', '.join(missing)}: the paper gives "
                                     "no values for them")
            if self.vft_chi_hatA <= self.chi_hat0:
                raise ParameterError("vft_chi_hatA must exceed chi_hat0")

    def replace(self, **changes) -> "Params":
        return dataclasses.replace(self, **changes)


VFT_FIELDS = ("vft_q0", "vft_A", "vft_chi_hat1", "vft_b", "vft_chi_hatA")


def check_value(f: dataclasses.Field, value):
    """Validate one documented field of any options dataclass; raise ParameterError naming it."""
    check = f.metadata.get("check", "any")
    name = f.name
    if check == "choice":
        if value not in f.metadata["choices"]:
            raise ParameterError(f"{name} = {value!r}: expected one of "
                                 f"{', '.join(map(str, f.metadata['choices']))}")
        return
    if value is None and "None" in str(f.type):
        return
    if str(f.type).startswith("str"):
        if not isinstance(value, str):
            raise ParameterError(f"{name} = {value!r}: expected a string")
        return
    if str(f.type) == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"{name} = {value!r}: expected true or false")
        return
    if str(f.type) == "tuple":
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                   and v > 0 for v in value):
            raise ParameterError(f"{name} = {value!r}: expected a list of positive numbers")
        return
    wants_int = str(f.type) == "int"
    if isinstance(value, bool) or not isinstance(value, int if wants_int else (int, float)):
        raise ParameterError(f"{name} = {value!r}: expected {'an integer' if wants_int else 'a number'}")
    if check == "vft":
        return
    if math.isnan(value) or math.isinf(value):
        raise ParameterError(f"{name} = {value!r}: expected a finite number")
    if check == "positive" and not value > 0:
        raise ParameterError(f"{name} = {value!r}: must be > 0 ({f.metadata.get('doc', '')})")
    if check == "nonnegative" and not value >= 0:
        raise ParameterError(f"{name} = {value!r}: must be >= 0 ({f.metadata.get('doc', '')})")


def describe(obj) -> list[dict]:
    """One dict per field of an options dataclass: name, value, symbol, unit, equation, doc."""
    return [dict(name=f.name, value=getattr(obj, f.name), **{k: f.metadata.get(k, "")
                 for k in ("symbol", "unit", "eq", "doc")}) for f in fields(obj)]
