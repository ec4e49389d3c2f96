"""fem_gouge: the STZ theory of sheared granular fault gouge with grain fragmentation
(Lieou, Elbanna & Carlson), solved with FEniCSx.

    import fem_gouge
    result = fem_gouge.run("homogeneous-fast", out="results/fast", overrides={"kappa0": 0.0})
"""
__version__ = "0.1.0"

from .params import Params, ParameterError  # noqa: E402
from .runner import RunResult, SolverError, run, simulate  # noqa: E402
from .scenario import Scenario, builtin_names, load  # noqa: E402

__all__ = ["Params", "ParameterError", "RunResult", "Scenario", "SolverError", "builtin_names",
           "load", "run", "simulate", "__version__"]
