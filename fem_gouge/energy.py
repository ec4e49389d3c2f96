"""Energy budget per unit volume (Sec. VIII, eq:first_law).

Rates are evaluated at the end of each time step with the time derivatives the step used
(udot = (u - base)/h, see stepping.py), and integrated over time by the trapezoidal rule
(second order); heat is the remainder of the first law in every rate, so
plastic work = fracture energy + compaction work + heat holds to round-off.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import laws
from .params import Params

ENERGY_COLUMNS = ("plastic_work", "fracture_energy", "compaction_work", "heat")


def local_rates(P: Params, s, chi, a, chidot, adot, gdot_pl, Lambdadot=None) -> dict:
    """Pointwise energy rates (W/m^3) of Sec. VIII; heat closes the first law.  gdot_pl: the
    plastic rate at (s, chi, a), which the callers have already; Lambdadot: the transient
    closure's dLambda/dt (None: quasi-stationary, laws.compaction_rate)."""
    plastic = laws.plastic_work_rate(P, s, gdot_pl)
    fracture = laws.fracture_rate(P, a, adot)
    compaction = laws.compaction_rate(P, chi, a, chidot, adot, Lambdadot)
    return dict(plastic_work=plastic, fracture_energy=fracture, compaction_work=compaction,
                heat=plastic - fracture - compaction)


@dataclass
class EnergyBudget:
    """Cumulative energies per unit volume (J/m^3), domain-averaged where space is resolved.
    Rates start at zero: the paper's runs start below yield, where nothing flows."""
    totals: dict = field(default_factory=lambda: dict.fromkeys(ENERGY_COLUMNS, 0.0))
    last_rates: dict = field(default_factory=lambda: dict.fromkeys(ENERGY_COLUMNS, 0.0))

    def add(self, dt: float, rates: dict):
        """Add one step, given the (domain-averaged) rates at its end, as from local_rates."""
        self.add_steps(np.array([dt]), {k: np.array([rates[k]], dtype=float) for k in rates})

    def add_steps(self, dts: np.ndarray, rates: dict) -> dict:
        """Add n steps of lengths dts with the rates (arrays of n) at their ends; return the
        totals after each step ({column: array of n}).  np.cumsum accumulates left to right, so
        the totals are bitwise those of adding the steps one by one."""
        out = {}
        for name in ENERGY_COLUMNS:
            new = np.asarray(rates[name], dtype=float)
            previous = np.concatenate([[self.last_rates[name]], new[:-1]])
            totals = np.cumsum(np.concatenate([[self.totals[name]], 0.5 * dts * (previous + new)]))
            out[name] = totals[1:]
            self.totals[name], self.last_rates[name] = float(totals[-1]), float(new[-1])
        return out

    def as_dict(self) -> dict:
        return dict(self.totals)

    def checkpoint_state(self) -> dict:
        return {"energy_totals": np.array([self.totals[n] for n in ENERGY_COLUMNS]),
                "energy_last_rates": np.array([self.last_rates[n] for n in ENERGY_COLUMNS])}

    def restore_state(self, data: dict):
        self.totals = dict(zip(ENERGY_COLUMNS, map(float, data["energy_totals"])))
        self.last_rates = dict(zip(ENERGY_COLUMNS, map(float, data["energy_last_rates"])))
