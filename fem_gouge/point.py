"""The homogeneous (0-D) problem: s(t), chi(t), a(t), no mesh.

    ds/dt   = G (gdot - gdot_pl)                (eq:sdot)
    dchi/dt = chi_source(s, chi, a)             (eq:chidot)
    da/dt   = a_rate(s, chi, a)                 (eq:adot1), only when kappa0 > 0
    dLambda/dt      = Lambda_rate               (eq:Lambda)  } only when closure='transient';
    dmu/dt          = mu_rate                   (eq:m)       } mu = atanh(m), see laws.py

Each implicit step (fem_gouge.stepping) is solved by Newton's method with the exact Jacobian at
every iteration, computed by complex-step differentiation of the laws (exact to round-off, no
truncation error); two to five unknowns make keeping a Jacobian pointless.
"""
from __future__ import annotations

import numpy as np

from . import energy, laws, parallel, problem
from .numerics import complex_step_jacobian, positive_fraction
from .scenario import Scenario

STZ_COLUMNS = ("Lambda", "m")      # series columns of the transient closure (m = tanh mu)


class PointProblem:
    """Implicit steps of the homogeneous equations, in the stepping protocol
    (fem_gouge.problem.Problem); serial (comm: fem_gouge.parallel.SELF)."""

    def __init__(self, scn: Scenario, comm=parallel.SELF):
        if comm.size != 1:
            raise ValueError("PointProblem is serial: three unknowns are not distributed")
        self.scn, self.comm = scn, comm
        self.P = scn.params
        self.gdot = scn.loading.gdot
        self.breakage = self.P.kappa0 > 0.0
        self.transient = self.P.closure == "transient"
        chi0 = scn.initial.chibar
        u0 = [scn.loading.s_init, chi0] + ([self.P.a0] if self.breakage else []) \
            + (list(laws.stz_initial(self.P, scn.loading.s_init, chi0, self.P.a0))
               if self.transient else [])
        self.u = np.array(u0, dtype=float)
        self._trial = None
        self.budget = energy.EnergyBudget()
        self._rows = []          # series rows of accepted steps not yet taken

    # --- unknowns -----------------------------------------------------------------------------
    def unpack(self, u):
        """(s, chi, a, stz): a = a0 without breakage, stz = (Lambda, mu) or None (laws.py)."""
        s, chi = u[0], u[1]
        a = u[2] if self.breakage else self.P.a0
        stz = (u[-2], u[-1]) if self.transient else None
        return s, chi, a, stz

    def rhs(self, u):
        """f(u) of du/dt = f(u); works on complex u for the complex-step Jacobian."""
        s, chi, a, stz = self.unpack(u)
        g = laws.gdot_pl(self.P, s, chi, a, stz)
        rates = [laws.s_rate(self.P, self.gdot, g), laws.chi_source(self.P, s, chi, a, stz)]
        if self.breakage:
            rates.append(laws.a_rate(self.P, s, chi, a, stz))
        if self.transient:
            rates += [laws.Lambda_rate(self.P, s, chi, a, stz),
                      laws.mu_rate(self.P, s, chi, a, stz)]
        return np.array(rates)

    def jacobian(self, u):
        """df/du by complex step (fem_gouge.numerics)."""
        return complex_step_jacobian(self.rhs, u)

    # --- stepping protocol --------------------------------------------------------------------
    def state(self):
        return self.u.copy()

    def magnitude(self, u):
        """Error scale per entry (fem_gouge.problem.magnitudes)."""
        s, chi, a, stz = self.unpack(np.asarray(u))
        m = problem.magnitudes(self.P, chi, a, s, stz)
        return np.array([m[2], m[0]] + ([m[1]] if self.breakage else [])
                        + (list(m[3:]) if self.transient else []))

    def trial_state(self):
        return self._trial.copy()

    def rate(self):
        return self.rhs(self.u)

    def try_step(self, t, h, base=None, guess=None, newton=None, jacobian="every"):
        """Newton on F(u) = u - base - h f(u) = 0 from guess (default: the accepted state),
        until newton.check (a fem_gouge.stepping.NewtonTest) says converged; ok=False if it
        fails.  The Jacobian is evaluated at every iteration, whatever `jacobian` asks."""
        u_old = self.u
        base = u_old if base is None else base
        u = (u_old if guess is None else np.asarray(guess, dtype=float)).copy()
        eye = np.eye(u.size)
        verdict, it = newton.CONTINUE, 0
        while verdict == newton.CONTINUE:
            it += 1
            # a wild iterate may overflow (exp(-mu) of the transient closure): it is then
            # non-finite and refused below, no warning needed
            with np.errstate(over="ignore", invalid="ignore"):
                F = u - base - h * self.rhs(u)
                try:
                    du = np.linalg.solve(eye - h * self.jacobian(u), -F)
                except np.linalg.LinAlgError:
                    return False, it, "Newton met a singular Jacobian"
            # keep chi, a and Lambda positive: shorten the Newton step if it would cross zero
            pos = slice(1, -1 if self.transient else None)
            lam = positive_fraction(u[pos], du[pos])
            u = u + lam * du
            if not np.all(np.isfinite(u)):
                return False, it, "Newton produced a non-finite state"
            verdict = newton.check(it, lam * du)
        if verdict == newton.DIVERGED:
            return False, it, f"Newton did not converge in {it} iterations"
        _, chi, a, stz = self.unpack(u)
        why = problem.reason(problem.violations(
            chi, a if self.breakage else None, self.unpack(u_old)[2] if self.breakage else None,
            Lam=stz[0] if self.transient else None))
        if why:
            return False, it, why
        self._trial, self._trial_rate = u, (u - base) / h
        return True, it, ""

    def accept(self, dt):
        """Make the trial state current and add the step's energy (rates at the new state)."""
        s, chi, a, stz = self.unpack(self._trial)
        _, chidot, adot, stzdot = self.unpack(self._trial_rate)
        self.budget.add(dt, energy.local_rates(self.P, s, chi, a, chidot,
                                               adot if self.breakage else 0.0,
                                               laws.gdot_pl(self.P, s, chi, a, stz),
                                               stzdot[0] if self.transient else None))
        self.u = self._trial
        self._rows.append(self.series_row())

    # --- checkpoint/restart -------------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        return {"u": self.u, **self.budget.checkpoint_state()}

    def restore_state(self, data: dict):
        self.u = np.array(data["u"], dtype=float)
        self.budget.restore_state(data)
        self._rows = []

    # --- output -------------------------------------------------------------------------------
    @property
    def series_columns(self):
        return ("stress", "chi", "a", "gdot_pl") + (STZ_COLUMNS if self.transient else ()) \
            + energy.ENERGY_COLUMNS

    def series_row(self) -> dict:
        s, chi, a, stz = self.unpack(self.u)
        row = dict(stress=s, chi=chi, a=a, gdot_pl=laws.gdot_pl(self.P, s, chi, a, stz))
        if self.transient:
            row.update(Lambda=stz[0], m=np.tanh(stz[1]))
        row.update(self.budget.as_dict())
        return row

    series_batch = 1      # rows are made at each accept: three numbers need no batching

    def take_series(self) -> dict:
        """The series columns of the steps accepted since the last call ({column: array})."""
        rows, self._rows = self._rows, []
        return {c: np.array([r[c] for r in rows]) for c in self.series_columns}

    def stats(self) -> dict:
        return {"unknowns": int(self.u.size)}
