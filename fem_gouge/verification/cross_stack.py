"""The same scenarios on two FEniCSx stacks (Debian 12: dolfinx 0.5.2; Debian 13: dolfinx 0.9):
stress, a_center and chi_center at every output strain of each case, stored per stack in
tests/data/cross_stack/<stack>.json and compared by tests/test_cross_stack.py.

    python -m fem_gouge.verification.cross_stack tests/data/cross_stack   # write this stack's copy

Run it on each stack after a change of the physics or of the numbers (on Debian 13 from here:
`tools/debian13.sh -- bash -c "make setup && .venv/bin/python -m fem_gouge.verification.cross_stack
tests/data/cross_stack"`, then copy the file out of the root).  Output strains: the strains a run
lands on exactly (runner.milestone_strains: profiles and output_strains) and the end strain.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

# name -> (scenario, option overrides): every kind, with and without breakage, kept short
CASES = {
    "homogeneous-fast": ("homogeneous-fast", {"output_strains": (0.1, 0.2, 0.3, 0.5)}),
    "disorder-limited": ("disorder-limited", {}),
    "disorder-limited, no breakage": ("disorder-limited", {"kappa0": 0.0}),
    "diffusion-limited": ("diffusion-limited", {}),
    "layer-2d to 0.2": ("layer-2d", {"end_strain": 0.2, "profiles": (0.1, 0.16, 0.2)}),
}
COLUMNS = {"homogeneous": ("stress", "chi", "a"), "band": ("stress", "chi_center", "a_center"),
           "layer": ("stress", "chi_center", "a_center")}
RTOL = 1e-8          # two stacks agree to this, relative to each column's largest value


def stack() -> str:
    """The name of this stack: dolfinx's version (the version that decides the numbers)."""
    import dolfinx
    return f"dolfinx-{dolfinx.__version__}"


def output_values(name: str) -> dict:
    """{"strain": [...], column: [...]} of one case at its output strains (one rank)."""
    from .. import runner
    scn_name, overrides = CASES[name]
    scn = runner.resolve(scn_name, overrides)
    series, _ = runner.simulate(scn)
    strains = sorted(set(runner.milestone_strains(scn)) | {scn.loading.end_strain})
    rows = [int(np.argmin(np.abs(series["strain"] - g))) for g in strains]
    for g, i in zip(strains, rows):
        if not math.isclose(series["strain"][i], g, rel_tol=1e-9):
            raise RuntimeError(f"{name}: no step landed on strain {g}")
    out = {"strain": [float(g) for g in strains]}
    out.update({c: [float(series[c][i]) for i in rows] for c in COLUMNS[scn.kind]})
    return out


def worst_difference(a: dict, b: dict) -> tuple[float, str]:
    """The largest |a - b| / max|a| over the columns and strains of two output_values, and
    where."""
    if a["strain"] != b["strain"]:
        return math.inf, "the output strains differ"
    worst, where = 0.0, ""
    for c in a:
        x, y = np.array(a[c]), np.array(b[c])
        d = float(np.max(np.abs(x - y)) / max(np.max(np.abs(x)), 1e-300))
        if d > worst:
            worst, where = d, f"{c} at strain {a['strain'][int(np.argmax(np.abs(x - y)))]:g}"
    return worst, where


def write(directory: Path) -> Path:
    """This stack's copy of every case: directory/<stack>.json."""
    import dolfinx
    import petsc4py
    data = {"stack": stack(), "versions": {"dolfinx": dolfinx.__version__,
                                           "petsc4py": petsc4py.__version__,
                                           "numpy": np.__version__,
                                           "python": sys.version.split()[0]},
            "cases": {name: output_values(name) for name in CASES}}
    path = Path(directory) / f"{stack()}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1) + "\n")
    return path


if __name__ == "__main__":
    print(write(Path(sys.argv[1] if len(sys.argv) > 1 else "tests/data/cross_stack")))
