"""Energy budget per unit volume (Sec. VIII, eq:first_law).

Rates are evaluated at the end of each backward Euler step, with the same increments the step
took (chidot = dchi/dt, adot = da/dt), and integrated with the same rule, so that
plastic work = fracture energy + compaction work + heat holds step by step.
"""
from __future__ import annotations

from dataclasses import dataclass, asdict

from . import laws
from .params import Params

ENERGY_COLUMNS = ("plastic_work", "fracture_energy", "compaction_work", "heat")


def local_rates(P: Params, s, chi, a, chidot, adot) -> dict:
    """Pointwise energy rates (W/m^3) of Sec. VIII; heat closes the first law."""
    plastic = laws.plastic_work_rate(P, s, chi, a)
    fracture = laws.fracture_rate(P, a, adot)
    compaction = laws.compaction_rate(P, chi, a, chidot, adot)
    return dict(plastic_work=plastic, fracture_energy=fracture, compaction_work=compaction,
                heat=plastic - fracture - compaction)


@dataclass
class EnergyBudget:
    """Cumulative energies per unit volume (J/m^3), domain-averaged where space is resolved."""
    plastic_work: float = 0.0
    fracture_energy: float = 0.0
    compaction_work: float = 0.0
    heat: float = 0.0

    def add(self, dt: float, rates: dict):
        """Add one step's (domain-averaged) rates, as returned by local_rates, times dt."""
        for name in ENERGY_COLUMNS:
            setattr(self, name, getattr(self, name) + dt * float(rates[name]))

    def as_dict(self) -> dict:
        return asdict(self)
