"""fem_gouge: the STZ theory of sheared granular fault gouge with grain fragmentation
(Lieou, Elbanna & Carlson), solved with FEniCSx.

    import fem_gouge
    result = fem_gouge.run("homogeneous-fast", out="results/fast", overrides={"kappa0": 0.0})

The names below are imported when first used, so that `fem-gouge` installs its signal handlers
before numpy, MPI or dolfinx load (fem_gouge.signals).
"""
import importlib

__version__ = "0.1.0"

_EXPORTS = {"Params": "params", "ParameterError": "params", "RunResult": "runner",
            "SolverError": "runner", "run": "runner", "simulate": "runner",
            "Scenario": "scenario", "builtin_names": "scenario", "load": "scenario"}
__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module 'fem_gouge' has no attribute {name!r}")
