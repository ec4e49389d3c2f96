"""Verification tools: code that checks fem_gouge, never part of a run.

    reference.py    an independent finite-volume method-of-lines solution of the 1-D band
                    problem (SciPy BDF/Radau), its convergence helpers and its CLI
                    (``python -m fem_gouge.verification.reference``)
    robustness.py   the hard-case suite: a band run checked at every accepted step
                    (admissible states, a <= a0, finite series, the first-law residual
                    against the one the model implies)
    elastic_states.py   an elastic layer's state with a band across it, the x-invariant
                    extension of a 1-D band run (banded_state)

Tests, benchmarks and demos import these; the product (fem_gouge and its CLI) never does.
They build on the product's shared pieces (fem_gouge.laws, numerics, problem, scenario) so
that a check and the code it checks evaluate the same laws.
"""
