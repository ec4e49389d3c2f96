"""Disorder-limited shear band (Sec. IX A; Figs. 2a, 5, 6 and 7 of the paper).

An aged gouge (chibar = 0.055) sheared slowly (gdot = 0.1 /s), with slightly more disorder at the
centre (chip = chibar/8, k = 10), with breakage (kappa0 = 0.1) and without (kappa0 = 0), beside
the homogeneous runs.  With breakage a finely comminuted band forms at y = 0 and stays narrow.

The band runs use the figure mesh fem_gouge.studies.FIGURE_MESH (426 cells), not the scenario's
cheaper default, so that the profiles are smooth.

    mpirun -n 2 .venv/bin/python demos/disorder_limited.py
"""
from fem_gouge.studies import FIGURE_MESH, breakage_comparison

figure = breakage_comparison("disorder-limited", "homogeneous-slow", "results/demos/disorder_limited",
                             overrides=FIGURE_MESH, title="disorder-limited, $\\dot\\gamma$ = 0.1/s")
if figure is not None:
    print(f"runs in results/demos/disorder_limited/kappa0=*/, figure {figure}")
