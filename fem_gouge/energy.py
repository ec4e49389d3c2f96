"""Energy budget per unit volume (Sec. VIII, eq:first_law).

Every energy has its own law (fem_gouge.laws): plastic work s gdot_pl, fracture energy
dU_G/dt (eq:U_G), compaction work p dV/dt (eq:V) and heat, the flux Q = K p X of eq:Q (athermal,
theta = 0) with the K that the chi equation implies.  Rates are evaluated at the end of each
time step with the time derivatives the step used (udot = (u - base)/h, see stepping.py), and
integrated over time by the trapezoidal rule (second order).

The first law then does not close by construction: its residual
    first_law_residual = plastic_work - fracture_energy - compaction_work - heat
is -p eps_Z Delta(Lambda) (predicted_residual): the term p eps_Z dLambda/dt of p dV/dt that the
derivation of the chi equation (eq:Xdot2) drops, plus the error of the time integration (and,
in a band, the work of the diffusion term of eq:Xdot3; docs/model.md, "Energy budget").
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import laws
from .params import Params

INTEGRATED = ("plastic_work", "fracture_energy", "compaction_work", "heat")
DIFFUSION = "diffusion_work"         # bands only: what the diffusion term of eq:Xdot3 adds
RESIDUAL = "first_law_residual"
BAND_INTEGRATED = INTEGRATED + (DIFFUSION,)
ENERGY_COLUMNS = INTEGRATED + (RESIDUAL,)                   # the series columns, 0-D
BAND_ENERGY_COLUMNS = BAND_INTEGRATED + (RESIDUAL,)         # the series columns, band, layer


def local_rates(P: Params, s, chi, a, chidot, adot, gdot_pl, Lambdadot=None) -> dict:
    """Pointwise energy rates (W/m^3) of Sec. VIII, one per INTEGRATED column.  gdot_pl: the
    plastic rate at (s, chi, a), which the callers have already; Lambdadot: dLambda/dt, by
    default that of the quasi-stationary Lambda(chi) (laws.Lambda_qs_rate); the transient
    closure passes its unknown's."""
    if Lambdadot is None:
        Lambdadot = laws.Lambda_qs_rate(P, chi, chidot)
    return dict(plastic_work=laws.plastic_work_rate(P, s, gdot_pl),
                fracture_energy=laws.fracture_rate(P, a, adot),
                compaction_work=laws.compaction_rate(P, chi, a, chidot, adot, Lambdadot),
                heat=laws.heat_rate(P, s, chi, a, gdot_pl, adot))


def diffusion_rate(P: Params, s, chi, a, chidot, stz=None):
    """The work rate of the diffusion term of eq:Xdot3, p C_eff gdot_pl div(D0 a^2 grad X)/V0
    = p eps_Z c0 (chidot - chi_source) (W/m^3): chidot the step's (source plus diffusion, the
    vertex rule making the source nodal; fem_gouge.forms), so that it also holds the Newton error
    of the step's chi equation, as the compaction rate does.  stz: the transient closure's
    (Lambda, mu) (laws.gdot_pl)."""
    return P.p * P.eps_Z * P.c0 * (chidot - laws.chi_source(P, s, chi, a, stz))


def residual(totals: dict):
    """The first-law residual of cumulative energies (numbers or arrays): plastic work minus
    fracture energy, compaction work and heat (eq:first_law)."""
    return (totals["plastic_work"] - totals["fracture_energy"] - totals["compaction_work"]
            - totals["heat"])


def predicted_residual(P: Params, Lambda_now, Lambda_start, diffusion_work=0.0):
    """The residual the model implies, -p eps_Z (Lambda_now - Lambda_start) - diffusion_work
    (Lambda: domain means where space is resolved; diffusion_work: the DIFFUSION column of a
    band); the computed one differs from it by the error of the time integration."""
    return -P.p * P.eps_Z * (np.asarray(Lambda_now) - Lambda_start) - diffusion_work


@dataclass
class EnergyBudget:
    """Cumulative energies per unit volume (J/m^3) of the names `integrated` (INTEGRATED, or
    BAND_INTEGRATED), domain-averaged where space is resolved.  Rates start at zero:
    the paper's runs start below yield, where nothing flows."""
    integrated: tuple = INTEGRATED
    totals: dict = field(init=False)
    last_rates: dict = field(init=False)

    def __post_init__(self):
        self.totals = dict.fromkeys(self.integrated, 0.0)
        self.last_rates = dict.fromkeys(self.integrated, 0.0)

    def add(self, dt: float, rates: dict):
        """Add one step, given the (domain-averaged) rates at its end, as from local_rates."""
        self.add_steps(np.array([dt]), {k: np.array([rates[k]], dtype=float) for k in rates})

    def add_steps(self, dts: np.ndarray, rates: dict) -> dict:
        """Add n steps of lengths dts with the rates (arrays of n) at their ends; return the
        totals and the residual after each step ({column: array of n}).  np.cumsum accumulates left to
        right, so the totals are bitwise those of adding the steps one by one."""
        out = {}
        for name in self.integrated:
            new = np.asarray(rates[name], dtype=float)
            previous = np.concatenate([[self.last_rates[name]], new[:-1]])
            totals = np.cumsum(np.concatenate([[self.totals[name]], 0.5 * dts * (previous + new)]))
            out[name] = totals[1:]
            self.totals[name], self.last_rates[name] = float(totals[-1]), float(new[-1])
        out[RESIDUAL] = residual(out)
        return out

    def as_dict(self) -> dict:
        """The totals and the residual now."""
        return dict(self.totals, **{RESIDUAL: residual(self.totals)})

    def checkpoint_state(self) -> dict:
        return {"energy_totals": np.array([self.totals[n] for n in self.integrated]),
                "energy_last_rates": np.array([self.last_rates[n] for n in self.integrated])}

    def restore_state(self, data: dict):
        if len(data["energy_totals"]) != len(self.integrated):
            raise ValueError(f"checkpoint holds {len(data['energy_totals'])} energies, this "
                             f"budget {len(self.integrated)} ({', '.join(self.integrated)})")
        self.totals = dict(zip(self.integrated, map(float, data["energy_totals"])))
        self.last_rates = dict(zip(self.integrated, map(float, data["energy_last_rates"])))
